//! A node's Events: at a priority below the control path, refusals dropped under congestion
//! (never waiting on the network) and lifecycle Events reliable ([`EventPubs`]), logged with `tracing`, and — for refusals — rate-limited
//! per group (a code, or a code and the key the refused payload came on): one per [`WINDOW`],
//! the next carrying how many were folded in meanwhile. So a
//! storm of bad messages costs a counter increment each, never a log line and a network
//! message each, and can never hold the step loop behind a backed-up Event stream.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use wmra_proto::v1;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait as _};

use crate::{zerr, BusError, EventSpec, EVENT_PRIORITY};

/// At most one refusal Event per code in this window.
pub const WINDOW: Duration = Duration::from_secs(1);

/// The two Event publishers of a node: refusals (rate-limited, the ones a storm multiplies) are
/// dropped under congestion; the few lifecycle Events a client waits for (`goal_admitted`,
/// `goal_rejected`, `run_finished`, ...) are reliable, so a storm that congests a subscriber's
/// link can never make `wmra goal` miss its goal's admission. Both below the control path.
#[derive(Debug)]
pub(crate) struct EventPubs {
    droppable: Publisher<'static>,
    reliable: Publisher<'static>,
}

pub(crate) async fn declare(session: &Session, key: String) -> Result<EventPubs, BusError> {
    let declare = |cc: CongestionControl| {
        session
            .declare_publisher(key.clone())
            .congestion_control(cc)
            .priority(EVENT_PRIORITY)
            .express(true)
    };
    Ok(EventPubs {
        droppable: declare(CongestionControl::Drop)
            .await
            .map_err(zerr(format!("declare publisher {key}")))?,
        reliable: declare(CongestionControl::Block)
            .await
            .map_err(zerr(format!("declare publisher {key}")))?,
    })
}

/// The refusals of one code since the last one published.
#[derive(Debug, Default)]
struct Fold {
    last_sent: Option<Instant>,
    folded: u64,
    /// The latest refusal folded in (published by the flush when no other comes).
    latest: Option<v1::Event>,
}

#[derive(Debug)]
pub(crate) struct Events {
    publishers: EventPubs,
    service: &'static str,
    source: String,
    epoch: AtomicU64,
    folds: Mutex<HashMap<String, Fold>>,
}

fn with_count(mut e: v1::Event, others: u64) -> v1::Event {
    if others > 0 {
        e.message.push_str(&format!(" [+{others} folded]"));
    }
    e
}

impl Events {
    pub(crate) fn new(publishers: EventPubs, service: &'static str, source: String) -> Self {
        Self {
            publishers,
            service,
            source,
            epoch: AtomicU64::new(0),
            folds: Mutex::new(HashMap::new()),
        }
    }

    pub(crate) fn epoch(&self) -> u64 {
        self.epoch.load(Ordering::Relaxed)
    }

    pub(crate) fn set_epoch(&self, epoch: u64) {
        self.epoch.store(epoch, Ordering::Relaxed);
    }

    fn folds(&self) -> std::sync::MutexGuard<'_, HashMap<String, Fold>> {
        self.folds.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn message(&self, ev: EventSpec<'_>) -> v1::Event {
        v1::Event {
            header: Some(wmra_proto::header_in(&self.source, self.epoch())),
            severity: ev.severity as i32,
            source: self.service.to_string(),
            code: ev.code.to_string(),
            message: ev.message,
            step: ev.step,
            t: ev.t,
            goal_id: ev.goal_id,
        }
    }

    fn log(&self, e: &v1::Event) {
        let (source, code, msg) = (&self.source, e.code.as_str(), e.message.as_str());
        match v1::Severity::try_from(e.severity) {
            Ok(v1::Severity::Info) => tracing::info!(source = %source, code, "{msg}"),
            Ok(v1::Severity::Warn) => tracing::warn!(source = %source, code, "{msg}"),
            _ => tracing::error!(source = %source, code, "{msg}"),
        }
    }

    /// The Event to send now for `ev`, or None when it is folded in.
    fn admit(&self, ev: EventSpec<'_>) -> Option<v1::Event> {
        let Some(group) = ev.fold.clone() else {
            return Some(self.message(ev));
        };
        let now = Instant::now();
        let msg = self.message(ev);
        let mut folds = self.folds();
        let f = folds.entry(group).or_default();
        if f.last_sent.is_some_and(|t| now - t < WINDOW) {
            f.folded += 1;
            f.latest = Some(msg);
            return None;
        }
        // This one goes out and stands for those folded in before it too.
        let others = std::mem::take(&mut f.folded);
        f.latest = None;
        f.last_sent = Some(now);
        Some(with_count(msg, others))
    }

    pub(crate) async fn publish(&self, ev: EventSpec<'_>) {
        let publisher = if ev.fold.is_some() {
            &self.publishers.droppable
        } else {
            &self.publishers.reliable
        };
        if let Some(e) = self.admit(ev) {
            self.log(&e);
            if let Err(err) = publisher.put(wmra_proto::encode(&e)).await {
                tracing::warn!("event not published: {err}");
            }
        }
    }

    /// The folded counts to publish: of codes whose last Event is older than `WINDOW`
    /// (`all`: every code). Each is the latest refusal folded in, standing for the others.
    fn due(&self, all: bool) -> Vec<v1::Event> {
        let now = Instant::now();
        let mut out = Vec::new();
        for f in self.folds().values_mut() {
            let old = f.last_sent.is_none_or(|t| now - t >= WINDOW);
            if f.folded > 0 && (all || old) {
                if let Some(latest) = f.latest.take() {
                    out.push(with_count(latest, f.folded - 1));
                }
                f.folded = 0;
                f.last_sent = Some(now);
            }
        }
        out
    }

    async fn flush_due(&self) {
        for e in self.due(false) {
            self.log(&e);
            if let Err(err) = self.publishers.droppable.put(wmra_proto::encode(&e)).await {
                tracing::warn!("event not published: {err}");
            }
        }
    }

    /// Publish every count still folded in (the node is going away).
    pub(crate) fn flush_all(&self) {
        for e in self.due(true) {
            self.log(&e);
            if let Err(err) = self.publishers.droppable.put(wmra_proto::encode(&e)).wait() {
                tracing::warn!("event not published: {err}");
            }
        }
    }
}

/// Publish the folded counts a window after they were folded in, for as long as the node
/// lives (outside a Tokio runtime: only when the next refusal comes or the node is dropped).
pub(crate) fn spawn_flusher(events: &Arc<Events>) {
    let weak = Arc::downgrade(events);
    if let Ok(rt) = tokio::runtime::Handle::try_current() {
        rt.spawn(async move {
            loop {
                tokio::time::sleep(WINDOW).await;
                let Some(e) = weak.upgrade() else { break };
                e.flush_due().await;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folded_counts_are_read_back() {
        assert_eq!(crate::folded_count("refused a goal [+41 folded]"), 41);
        assert_eq!(crate::folded_count("refused a goal"), 0);
        assert_eq!(
            crate::folded_count(&with_count(v1::Event::default(), 3).message),
            3
        );
    }
}
