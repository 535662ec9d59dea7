//! `wmra-bridge`: the bus's recorder and its window into Rerun.
//!
//! It subscribes to `record/state`, `record/torque` (the droppable copies of the control path:
//! a bridge that is slow or cut off loses messages there, never holds up the lockstep, and
//! fills the gap from `state/history`), `plan/*`, `admission/*`, `event` and `clock` (checking
//! each message with `wmra_proto::valid`, and keeping to the run epoch of the first state or
//! clock status it sees) and
//! - writes the JSON-lines recording of the run (`--record FILE.jsonl`): one line per plant
//!   step, `{"step":k,"t":s,"q":[dof],"qd":[dof],"tau":[dof]}` (each joint vector with the
//!   model's DOF count of entries: 4, or 5 with the rail), in step order, with the torque held
//!   from that state to the next; numbers round-trip bit-exactly ([`recorder`]);
//! - writes the same lines as MCAP as they complete (`--mcap FILE.mcap`, [`mcap`]: joint
//!   states, frame transforms, the scene and the URDF, on sim time), on a thread of its own;
//! - streams the run to Rerun (`--save FILE.rrd`, `--connect-viewer [URL]`, `--spawn`) on the
//!   `sim_time` and `step` timelines: the static scene, the moving arm, the tool trail, goals,
//!   planned paths, plots and events, with a default layout ([`telemetry`], [`scene`],
//!   [`blueprint`], [`path`]); the arm rides the model's track (lines and arcs) and rail.
//!   The logging runs on its own thread behind a bounded queue, and only every `every`-th
//!   step is logged, so it does not hold up a lockstep run.
//!
//! A bridge that restarts (`--append`: it continues its file after the last complete line),
//! or that notices it missed steps (a state two steps ahead of the next line, or a second
//! without any), fetches them from the plant's `state/history`; when the plant no longer holds
//! them the bridge says so (`record_unrecoverable`) and exits non-zero. A step received again
//! with other contents than the line written is an error Event (`state_conflict`,
//! `torque_conflict`) and is never written.
//!
//! The run ends at `ClockStatus FINISHED` (every line through its step written and flushed)
//! or on shutdown. A record that does not hold every step from 0 through the FINISHED step is
//! a failure: an Event `record_incomplete` and an error from [`main`] (and `wmra run`).
//!
//! The model is a [`Chain`] (the arm, its track, the optional rail): messages are checked with
//! its DOF count, and the drawing follows its frames.
//!
//! Modules: [`mod@core`] (the bridge's decisions, I/O-free: [`Core::on`] takes one input and
//! returns what to publish, draw, fetch or end with), [`params`] (TOML parameters),
//! [`recorder`] (pairing and JSONL, no I/O of its own),
//! [`joints`] (a record's joint vector), [`jsonl`] (the file, written on its own thread),
//! [`mcap`] (the MCAP output of a run and of `wmra export`),
//! [`telemetry`] (Rerun logging), [`names`] (entity paths and timelines), [`scene`] (static
//! geometry), [`blueprint`] (the layout), [`path`] (trajectory → Cartesian path),
//! [`rerun_sink`] (where Rerun data goes), [`args`] (the command line); this file's [`run`]
//! feeds the core from Zenoh and carries its outputs out.

pub mod args;
pub mod blueprint;
pub mod core;
pub mod joints;
pub mod jsonl;
mod lookup;
pub mod mcap;
pub mod names;
pub mod params;
pub mod path;
pub mod recorder;
pub mod rerun_sink;
pub mod scene;
pub mod telemetry;

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use rerun::RecordingStream;
use tokio::time::Instant;
use wmra_bus::{EventSpec, Node, ServiceParams, Sub};
use wmra_model::chain::Chain;
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

pub use args::{main, Args};
pub use core::{Core, Ending, Input, Output};
pub use joints::Joints;
pub use jsonl::JsonlFile;
use lookup::plan_history;
pub use names::{paths, SIM_TIME, STEP};
pub use params::Params;
pub use recorder::{
    completeness, parse_lines, Line, Notice, Recorder, StateRec, StepRecord, TorqueRec,
};
pub use rerun_sink::{open_rerun, open_rerun_async, RerunSink, APP_ID, DEFAULT_VIEWER_URL};
pub use telemetry::{Telemetry, TelemetryStats, Worker};
pub use wmra_bus::ParamsError;

/// Everything the bridge needs.
#[derive(Debug, Clone)]
pub struct Config {
    /// Keys of the run.
    pub topics: Topics,
    /// Instance name (liveliness token `alive/bridge/<instance>`).
    pub instance: String,
    /// The model: the arm on its track and rail (the DOF count of the messages, the forward
    /// kinematics of the drawing, the scene's dimensions).
    pub model: Chain,
    /// Parameters.
    pub params: Params,
    /// The JSON-lines recording to write.
    pub record: Option<PathBuf>,
    /// The MCAP file to write as the run goes ([`mcap`]: every line, as `wmra export` writes
    /// the record).
    pub mcap: Option<PathBuf>,
    /// Where Rerun data goes (used by [`main`] to call [`open_rerun_async`]).
    pub rerun: RerunSink,
}

/// How a run of the bridge ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Plant steps completed (lines written when recording).
    pub steps_written: u64,
    /// The first step completed.
    pub first_step: Option<u64>,
    /// The last step completed.
    pub last_step: Option<u64>,
    /// True when the run ended with `ClockStatus FINISHED` (false: shutdown).
    pub finished: bool,
    /// `ClockStatus.success` of the FINISHED status.
    pub success: bool,
    /// `ClockStatus.reason` of the FINISHED status, or why the bridge stopped.
    pub reason: String,
    /// Steps that could not be recorded (their state or torque never came, or was refused).
    pub steps_missing: u64,
    /// Payloads refused (decode errors, schema mismatches, invalid fields).
    pub refused: u64,
    /// Messages of another run epoch than this record's, left out.
    pub other_epoch: u64,
    /// Why the record is not complete (every step from 0, or from the first with
    /// `allow_late_start`, through the FINISHED step), when it is not; `None` without a record.
    pub incomplete: Option<String>,
    /// Events received on the bus.
    pub events_received: u64,
    /// What went to Rerun.
    pub telemetry: TelemetryStats,
}

struct Subs {
    state: Sub<v1::JointState>,
    torque: Sub<v1::TorqueCommand>,
    plan: Sub<v1::PlanResult>,
    admission: Sub<v1::Admission>,
    event: Sub<v1::Event>,
    clock: Sub<v1::ClockStatus>,
}

impl Subs {
    /// Refusals the subscriptions counted without queueing them (they came while another
    /// waited to be reported).
    fn take_folded(&self) -> u64 {
        self.state.take_folded()
            + self.torque.take_folded()
            + self.plan.take_folded()
            + self.admission.take_folded()
            + self.event.take_folded()
            + self.clock.take_folded()
    }
}

/// Record (and stream to Rerun, when `rec` is given) until `ClockStatus FINISHED` or
/// `shutdown`. Subscribers are declared before the liveliness token
/// `alive/bridge/<instance>`: a launcher that waits for the token loses no step.
pub async fn run(
    session: &zenoh::Session,
    cfg: Config,
    rec: Option<RecordingStream>,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<Summary> {
    cfg.params.validate(&cfg.model)?;
    let dof = cfg.model.dof();
    let p = cfg.params.clone();
    let topics = cfg.topics.clone();
    let (out, existing) = match &cfg.record {
        Some(path) if p.append => {
            let (f, e) = JsonlFile::append(path, dof)
                .with_context(|| format!("--record {}", path.display()))?;
            if let Some(e) = &e {
                tracing::info!(
                    record = %path.display(),
                    lines = e.lines,
                    last_step = e.last.step,
                    cut_bytes = e.cut,
                    "appending to the record after its last complete line"
                );
            }
            (Some(f), e)
        }
        Some(path) => (
            Some(JsonlFile::create(path).with_context(|| format!("--record {}", path.display()))?),
            None,
        ),
        None => (None, None),
    };
    let mcap = match &cfg.mcap {
        Some(path) => Some(
            mcap::McapFile::create(path, &cfg.model)
                .with_context(|| format!("--mcap {}", path.display()))?,
        ),
        None => None,
    };
    // The blueprint and the static scene go out first (the workspace maps take a moment), before
    // the bridge shows up on the bus.
    let worker = match rec {
        Some(rec) => {
            let mut w = Worker::spawn(
                Telemetry::new(rec, cfg.model.clone(), p.telemetry()),
                p.queue,
                Duration::from_secs_f64(p.stall_timeout),
            )
            .context("starting the Rerun logging thread")?;
            w.ready().await;
            Some(w)
        }
        None => None,
    };
    let builder = Node::join(session, topics.clone(), service::BRIDGE, &cfg.instance).await?;
    let subs = Subs {
        state: builder.subscriber(topics.record_state()).await?,
        torque: builder.subscriber(topics.record_torque()).await?,
        plan: builder.subscriber(topics.plan_all()).await?,
        admission: builder.subscriber(topics.admission_all()).await?,
        event: builder.subscriber(topics.event()).await?,
        clock: builder.subscriber(topics.clock()).await?,
    };
    let node = builder.announce().await?;
    let mut recorder = Recorder::new(out, p.max_pending_steps);
    if let Some(e) = existing {
        recorder.resume_after(e.first, e.last, e.lines);
    }
    let timing = core::Timing {
        finish_timeout: Duration::from_secs_f64(p.finish_timeout),
        linger: Duration::from_secs_f64(p.linger),
        idle: Duration::from_secs(1),
        refetch: Duration::from_millis(250),
    };
    let mut core = Core::new(
        topics.clone(),
        dof,
        timing,
        recorder,
        worker.is_some(),
        p.every,
        Instant::now(),
    );
    if mcap.is_some() {
        core = core.with_lines();
    }
    if worker.is_some() {
        // Drawn once the first state says which run this is.
        let plans = plan_history(session, &topics, Duration::from_secs_f64(p.history_timeout))
            .await
            .into_iter()
            .filter(|plan| plan.outcome.is_some())
            .collect();
        core = core.with_plan_history(plans);
    }
    let mut io = Io {
        node,
        session: session.clone(),
        history_key: topics.state_history(),
        history_wait: Duration::from_secs_f64(p.history_timeout.max(1.0)),
        worker,
        mcap,
    };

    // A restarted bridge: what it missed while it was down (and whether the run is over).
    let mut ending = None;
    if p.append && cfg.record.is_some() {
        let outs = core.resume(Instant::now());
        ending = io.apply(&mut core, outs).await?;
    }
    tokio::pin!(shutdown);
    let ending = match ending {
        Some(e) => e,
        None => loop {
            let next = core.next_deadline();
            let input = tokio::select! {
                _ = &mut shutdown => Input::Shutdown,
                _ = sleep_until(next), if next.is_some() => Input::Tick,
                r = subs.torque.recv_raw() => r.map_or_else(|_| Input::Closed(subs.torque.key().to_string()), Input::Torque),
                r = subs.state.recv_raw() => r.map_or_else(|_| Input::Closed(subs.state.key().to_string()), Input::State),
                r = subs.clock.recv_raw() => r.map_or_else(|_| Input::Closed(subs.clock.key().to_string()), Input::Clock),
                r = subs.plan.recv_raw() => r.map_or_else(|_| Input::Closed(subs.plan.key().to_string()), Input::Plan),
                r = subs.admission.recv_raw() => r.map_or_else(|_| Input::Closed(subs.admission.key().to_string()), Input::Admission),
                r = subs.event.recv_raw() => r.map_or_else(|_| Input::Closed(subs.event.key().to_string()), Input::Event),
            };
            let control = matches!(input, Input::State(_) | Input::Torque(_));
            let outs = core
                .on(Instant::now(), input)
                .context("writing the JSONL recording")?;
            if let Some(e) = io.apply(&mut core, outs).await? {
                break e;
            }
            if control {
                if let Some(e) = io.drain_ready(&mut core, &subs).await? {
                    break e;
                }
            }
        },
    };
    let (outs, file) = core
        .close(ending.through)
        .context("writing the JSONL recording")?;
    io.apply(&mut core, outs).await?;
    if let Some(file) = file {
        tokio::task::spawn_blocking(move || file.finish())
            .await
            .context("the JSONL writer")?
            .context("writing the JSONL recording")?;
    }
    if let Some(m) = io.mcap.take() {
        let path = cfg.mcap.clone().unwrap_or_default();
        tokio::task::spawn_blocking(move || m.finish())
            .await
            .context("the MCAP writer")?
            .with_context(|| format!("writing the MCAP file {}", path.display()))?;
    }
    let telemetry = match io.worker.take() {
        Some(w) => w.finish().await,
        None => TelemetryStats::default(),
    };
    let counts = core.counts();
    let first_step = core.recorder().first();
    let last_step = core.recorder().last().map(|r| r.state.step);
    let incomplete = cfg.record.as_ref().and_then(|path| {
        completeness(
            first_step,
            last_step,
            ending.through,
            counts.steps_missing,
            p.allow_late_start,
        )
        .map(|why| format!("the record {} is incomplete: {why}", path.display()))
    });
    if let Some(why) = &ending.fatal {
        io.node
            .event(EventSpec::error("record_unrecoverable", why.clone()))
            .await;
        anyhow::bail!("{why}");
    }
    if let Some(why) = &incomplete {
        io.node
            .event(EventSpec::error("record_incomplete", why.clone()))
            .await;
    } else if let (true, Some(through)) = (ending.finished, ending.through) {
        io.sync_epoch(&core);
        // The plant serves its history until its recorder says this (or `history_linger`).
        let what = match &cfg.record {
            Some(path) => format!("the record {} holds", path.display()),
            None => "the bridge has seen".to_string(),
        };
        io.node
            .event(
                EventSpec::info(
                    wmra_proto::topics::code::RECORD_COMPLETE,
                    format!("{what} every step through the FINISHED step {through}"),
                )
                .at(through, core.recorder().last().map_or(0.0, |r| r.state.t)),
            )
            .await;
    }
    let summary = Summary {
        steps_written: core.recorder().steps_written(),
        first_step,
        last_step,
        finished: ending.finished,
        success: ending.success,
        reason: ending.reason,
        steps_missing: counts.steps_missing,
        refused: counts.refused + subs.take_folded(),
        other_epoch: counts.other_epoch,
        incomplete,
        events_received: counts.events_received,
        telemetry,
    };
    tracing::info!(?summary, "bridge done");
    Ok(summary)
}

/// The bridge's side of the bus: its node, the history query, the Rerun thread.
struct Io {
    node: Node,
    session: zenoh::Session,
    history_key: String,
    /// Bound on a `state/history` query.
    history_wait: Duration,
    worker: Option<Worker>,
    mcap: Option<mcap::McapFile>,
}

impl Io {
    /// Carry out `outputs` in order (a fetch's answers go back into `core` at once); `Some`
    /// when the receive loop is over.
    async fn apply(
        &mut self,
        core: &mut Core<JsonlFile>,
        outputs: Vec<Output>,
    ) -> anyhow::Result<Option<Ending>> {
        // The bridge speaks in the epoch of the run it records, from its first state on.
        self.sync_epoch(core);
        let mut queue = std::collections::VecDeque::from(outputs);
        while let Some(o) = queue.pop_front() {
            match o {
                Output::Event(e) => self.node.event(e).await,
                Output::Telemetry(m) => {
                    if let Some(w) = &self.worker {
                        w.send(m).await;
                    }
                }
                Output::Line(l) => {
                    if let Some(m) = &mut self.mcap {
                        m.line(&l).context("writing the MCAP file")?;
                    }
                }
                Output::Step(r) => {
                    if let Some(w) = &self.worker {
                        w.send(telemetry::Msg::Step(Box::new(r))).await;
                    }
                }
                Output::Fetch { from } => {
                    let answers = wmra_bus::query_all::<v1::StateHistory>(
                        &self.session,
                        &format!("{}?from={from}", self.history_key),
                        self.history_wait,
                    )
                    .await
                    .map_err(|e| format!("{e:#}"));
                    let more = core
                        .on(Instant::now(), Input::History(answers))
                        .context("writing the JSONL recording")?;
                    for (i, m) in more.into_iter().enumerate() {
                        queue.insert(i, m);
                    }
                }
                Output::End(e) => return Ok(Some(e)),
            }
            self.sync_epoch(core);
        }
        Ok(None)
    }

    fn sync_epoch(&self, core: &Core<JsonlFile>) {
        if let Some(epoch) = core.epoch() {
            if self.node.epoch() != epoch {
                self.node.set_epoch(epoch);
            }
        }
    }

    /// Take the states and torques already queued without going back through `select!`
    /// (which re-arms six subscriptions per message): a cheap receive path at high rates.
    async fn drain_ready(
        &mut self,
        core: &mut Core<JsonlFile>,
        subs: &Subs,
    ) -> anyhow::Result<Option<Ending>> {
        for _ in 0..1024 {
            let mut any = false;
            for input in [
                subs.torque.try_recv_raw().map(Input::Torque),
                subs.state.try_recv_raw().map(Input::State),
            ]
            .into_iter()
            .flatten()
            {
                any = true;
                let outs = core
                    .on(Instant::now(), input)
                    .context("writing the JSONL recording")?;
                if let Some(e) = self.apply(core, outs).await? {
                    return Ok(Some(e));
                }
            }
            if !any {
                break;
            }
        }
        Ok(None)
    }
}

async fn sleep_until(at: Option<Instant>) {
    match at {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}
