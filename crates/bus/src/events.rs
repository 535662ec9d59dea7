//! A node's Events: queued by the caller (never waiting on the network: the step loop only
//! pushes onto a bounded in-memory queue) and sent, in order and reliably, by a task of their
//! own at a priority below the control path; logged with `tracing`, and — for refusals — rate-limited
//! per group (a code, or a code and the key the refused payload came on): one per [`WINDOW`],
//! the next carrying how many were folded in meanwhile. So a
//! storm of bad messages costs a counter increment each, never a log line and a network
//! message each, and can never hold the step loop behind a backed-up Event stream.
//!
//! The Events of one process go out at least [`SPACING`] apart (at most 100 a second, all
//! nodes together): the secured deployment's router lets each connection put on `event` at
//! most [`ROUTER_EVENT_HZ`] times a second, and a legitimate stream stays below it even when
//! the network delays one Event and delivers it together with the next.

use std::collections::{HashMap, VecDeque};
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

/// Events waiting for the sender task at most; past it a new Event is dropped and counted
/// (logged once per [`WINDOW`]): the step loop never waits for the network.
pub const QUEUE_CAP: usize = 4096;

/// The least time between two Events this process sends ([`spaced`]).
pub const SPACING: Duration = Duration::from_millis(10);

/// The rate of Events per connection above which the secured deployment's router drops them
/// (Zenoh's downsampling interceptor, written by `wmra pki init`): a minimum interval of
/// 2 ms, 5 times under [`SPACING`], so only a delay of more than 8 ms between two Events
/// could bring a legitimate pair within it.
pub const ROUTER_EVENT_HZ: f64 = 500.0;

/// When this process last sent an Event (or is due to).
static LAST_SENT: Mutex<Option<Instant>> = Mutex::new(None);

/// How long to wait before the next Event may go out, and the slot taken for it.
fn spaced() -> Duration {
    let now = Instant::now();
    let mut last = LAST_SENT.lock().unwrap_or_else(|p| p.into_inner());
    let at = last.map_or(now, |t| (t + SPACING).max(now));
    *last = Some(at);
    at - now
}

/// Past this, [`Events::flush_all`] gives up spacing the Events still queued (a node going
/// away does not wait longer for its last Events).
const FLUSH_BUDGET: Duration = Duration::from_secs(1);

/// The node's Event publisher: reliable (a refusal or a `goal_admitted` that reaches the
/// network is delivered even through a congested link), below the control path. Only the
/// sender task waits on it.
pub(crate) async fn declare(
    session: &Session,
    key: String,
) -> Result<Publisher<'static>, BusError> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .priority(EVENT_PRIORITY)
        .express(true)
        .await
        .map_err(zerr(|| format!("declare publisher {key}")))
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
    publisher: Publisher<'static>,
    /// Events admitted and logged, not sent yet (the sender task's work).
    queue: Mutex<VecDeque<v1::Event>>,
    wake: tokio::sync::Notify,
    /// Events dropped because the queue was full.
    overflow: AtomicU64,
    /// No sender task (no Tokio runtime at announce): send at once, blocking.
    direct: std::sync::atomic::AtomicBool,
    /// The sender task holds an Event taken off the queue and not yet put.
    in_flight: std::sync::atomic::AtomicBool,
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
    pub(crate) fn new(
        publisher: Publisher<'static>,
        service: &'static str,
        source: String,
    ) -> Self {
        Self {
            publisher,
            queue: Mutex::new(VecDeque::new()),
            wake: tokio::sync::Notify::new(),
            overflow: AtomicU64::new(0),
            direct: std::sync::atomic::AtomicBool::new(true),
            in_flight: std::sync::atomic::AtomicBool::new(false),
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
        let also = ev.also;
        let msg = self.message(ev);
        let mut folds = self.folds();
        let f = folds.entry(group).or_default();
        if f.last_sent.is_some_and(|t| now - t < WINDOW) {
            f.folded += 1 + also;
            f.latest = Some(msg);
            return None;
        }
        // This one goes out and stands for those folded in before it too.
        let others = std::mem::take(&mut f.folded);
        f.latest = None;
        f.last_sent = Some(now);
        Some(with_count(msg, others + also))
    }

    pub(crate) async fn publish(&self, ev: EventSpec<'_>) {
        if let Some(e) = self.admit(ev) {
            self.log(&e);
            self.enqueue(e);
        }
    }

    /// Hand `e` to the sender task (or send it at once without one). Never waits.
    fn enqueue(&self, e: v1::Event) {
        if self.direct.load(Ordering::Relaxed) {
            self.send_now(&e);
            return;
        }
        {
            let mut q = self.queue.lock().unwrap_or_else(|p| p.into_inner());
            if q.len() >= QUEUE_CAP {
                let n = self.overflow.fetch_add(1, Ordering::Relaxed) + 1;
                if n == 1 || n.is_power_of_two() {
                    tracing::warn!(
                        "{n} Event(s) dropped: {QUEUE_CAP} already wait for the network ({})",
                        e.code
                    );
                }
                return;
            }
            q.push_back(e);
        }
        self.wake.notify_one();
    }

    fn send_now(&self, e: &v1::Event) {
        std::thread::sleep(spaced());
        self.put_blocking(e);
    }

    fn put_blocking(&self, e: &v1::Event) {
        if let Err(err) = self.publisher.put(wmra_proto::encode(e)).wait() {
            tracing::warn!("event not published: {err}");
        }
    }

    /// Send what is queued, in order (the sender task).
    async fn send_queued(&self) {
        loop {
            if self
                .queue
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .is_empty()
            {
                break;
            }
            // Spaced before it is taken: a node going away ([`Events::flush_all`]) sends
            // what is still queued itself and waits only for an Event already taken.
            tokio::time::sleep(spaced()).await;
            let next = {
                let mut q = self.queue.lock().unwrap_or_else(|p| p.into_inner());
                let e = q.pop_front();
                self.in_flight.store(e.is_some(), Ordering::Release);
                e
            };
            let Some(e) = next else { break };
            if let Err(err) = self.publisher.put(wmra_proto::encode(&e)).await {
                tracing::warn!("event not published: {err}");
            }
            self.in_flight.store(false, Ordering::Release);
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

    fn flush_due(&self) {
        for e in self.due(false) {
            self.log(&e);
            self.enqueue(e);
        }
    }

    /// Send everything still queued and every count still folded in (the node is going
    /// away), blocking.
    pub(crate) fn flush_all(&self) {
        self.direct.store(true, Ordering::Relaxed);
        let queued: Vec<v1::Event> = self
            .queue
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .drain(..)
            .collect();
        let due = self.due(true);
        for e in &due {
            self.log(e);
        }
        let until = Instant::now() + FLUSH_BUDGET;
        // The sender task's Event in flight goes out before the node does.
        while self.in_flight.load(Ordering::Acquire) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(1));
        }
        let all: Vec<&v1::Event> = queued.iter().chain(&due).collect();
        let mut unsent = 0usize;
        for (i, e) in all.iter().enumerate() {
            let wait = spaced();
            if Instant::now() + wait > until {
                unsent = all.len() - i;
                break;
            }
            std::thread::sleep(wait);
            self.put_blocking(e);
        }
        if unsent > 0 {
            tracing::warn!(
                "{unsent} Event(s) not sent: the node went away with more queued than {} s of Events at one per {} ms",
                FLUSH_BUDGET.as_secs_f64(),
                SPACING.as_millis()
            );
        }
    }
}

/// The sender task: sends queued Events as they come, and the folded counts a window after
/// they were folded in, for as long as the node lives. Outside a Tokio runtime there is no
/// task and every Event is sent at once (blocking).
pub(crate) fn spawn_flusher(events: &Arc<Events>) {
    let weak = Arc::downgrade(events);
    if let Ok(rt) = tokio::runtime::Handle::try_current() {
        events.direct.store(false, Ordering::Relaxed);
        rt.spawn(async move {
            let mut next_flush = tokio::time::Instant::now() + WINDOW;
            loop {
                let woken = {
                    let Some(e) = weak.upgrade() else { break };
                    let notified = e.wake.notified();
                    tokio::pin!(notified);
                    // Register before looking, so a push between the two is not missed.
                    notified.as_mut().enable();
                    // Holds the node's Events at most until next_flush (a WINDOW): a node
                    // dropped meanwhile is gone at the next turn.
                    if e.queue.lock().unwrap_or_else(|p| p.into_inner()).is_empty() {
                        tokio::select! {
                            _ = notified => true,
                            _ = tokio::time::sleep_until(next_flush) => false,
                        }
                    } else {
                        true
                    }
                };
                let Some(e) = weak.upgrade() else { break };
                if !woken || tokio::time::Instant::now() >= next_flush {
                    e.flush_due();
                    next_flush = tokio::time::Instant::now() + WINDOW;
                }
                e.send_queued().await;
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
