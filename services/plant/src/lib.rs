//! `wmra-plant`: the simulated arm and the owner of sim time.
//!
//! It integrates the forward dynamics of the model's chain (`wmra_model::chain`: the arm on its
//! track, straight or round the chair, and on the optional vertical rail) with its RK4 plant
//! step (joint limits, the track's ends and the rail's are physical: one-sided spring-dampers
//! inside the ODE, see `wmra_model::chain::integrator::end_stop_forces`), publishes a
//! `JointState` per control step (joint vectors of the model's `dof` entries, 4 or 5), admits
//! goals at a step (forwarding each to its planner as an `Admission`), and in lockstep mode (the
//! default) integrates step `k → k+1` only once the `TorqueCommand` for step `k` is there; it
//! learns where the goals stand from that torque stream alone. See ARCHITECTURE.md for the
//! protocol.
//!
//! Modules: [`params`] (the TOML parameters and their validation), [`clock`] (the pure
//! bookkeeping: admission, torque acceptance, the end-of-run test — no I/O), [`goals`] (goals
//! waiting for their planner's token, bounded by `planner_timeout`), [`checkpoint`] (the
//! versioned, atomically written checkpoint a plant resumes from), [`history`] (the bounded
//! history of steps behind the `state/history` queryable), [`faults`] (the fault script of
//! `--faults`: parsing and scheduling by sim step, pure), and this file's [`run`], which wires
//! them to Zenoh.

pub mod args;
pub mod checkpoint;
pub mod clock;
pub mod core;
pub mod faults;
pub mod goals;
pub mod history;
mod io;
pub mod params;

use std::collections::HashMap;
use std::future::Future;
use std::time::Duration;

use tokio::time::Instant;
use wmra_bus::{Liveness, Node, ServiceConfig, ServiceParams};
use wmra_model::chain::integrator::{plant_step, ChainState};
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_proto::topics::service;
use wmra_proto::v1;

pub use args::{main, Args};
pub use checkpoint::{Checkpoint, CheckpointError};
pub use clock::{Clock, StepEnd, TorqueVerdict};
pub use core::{Input, Output, Plant, SLOW_STEP};
pub use goals::WaitingGoals;
use io::Io;
pub use params::{ClockModeParam, OverrunParam, Params, StartParam};
pub use wmra_bus::ParamsError;

/// Everything the plant needs (instance: liveliness token `alive/plant/<instance>`; the model
/// is the one it integrates).
pub type Config = ServiceConfig<Params>;

/// How a run of the plant ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Last state published.
    pub last_step: u64,
    /// Its sim time.
    pub t: f64,
    /// True when it finished as asked (goal reached, at rest); false on failure or shutdown.
    pub success: bool,
    /// Why it ended.
    pub reason: String,
    /// Realtime mode: steps whose torque missed its deadline.
    pub missed_deadlines: u64,
    /// Realtime mode: sim seconds per wall second from the start to the last step.
    pub realtime_factor: Option<f64>,
    /// Realtime mode: the largest lag of a step behind its schedule, wall s.
    pub max_lag: Option<f64>,
    /// Realtime mode with `on_overrun = "lockstep"`: the step it fell back to lockstep at.
    pub fell_back_at: Option<u64>,
    /// The step that took longest in wall time, from its state to the next one, and that
    /// time in s (a pause counts; what a stalled peer or recorder cost the run).
    pub longest_step: Option<(u64, f64)>,
    /// How many steps took longer than [`SLOW_STEP`] of wall time, and their wall time
    /// in all, s (what held-up steps cost the run).
    pub slow_steps: (u64, f64),
    /// The last state published (slot 4 is 0 at 4 DOF).
    pub final_state: ChainState,
    /// When the run ended because the latest goal was rejected: its `(code, reason)`.
    pub rejection: Option<(String, String)>,
}

/// [`run`] as a task of its own on `session` (what an embedded run and the tests do).
pub fn spawn(
    session: &zenoh::Session,
    cfg: Config,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> tokio::task::JoinHandle<anyhow::Result<Outcome>> {
    let session = session.clone();
    tokio::spawn(async move { run(&session, cfg, shutdown).await })
}

/// Run the plant until the run finishes (with `stop_at_rest`), a STOP command, or `shutdown`.
pub async fn run(
    session: &zenoh::Session,
    cfg: Config,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<Outcome> {
    cfg.params.validate(&cfg.model)?;
    let topics = cfg.topics.clone();
    let checkpoint_path = cfg
        .params
        .checkpoint_dir
        .as_ref()
        .map(|d| checkpoint::path_in(d, topics.run()));
    let resumed = match (&checkpoint_path, cfg.params.resume) {
        (Some(path), true) => match Checkpoint::read(path)? {
            Some(cp) => {
                cp.check(
                    path,
                    topics.run(),
                    &checkpoint::physics(&cfg.model, &cfg.params),
                    cfg.params.epoch,
                )?;
                let clock = Clock::resume(cfg.model.clone(), cfg.params.clone(), &cp)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                tracing::info!(
                    checkpoint = %path.display(),
                    step = cp.step,
                    epoch = cp.epoch,
                    "plant resuming from its checkpoint"
                );
                Some(clock)
            }
            None => {
                tracing::info!(checkpoint = %path.display(), "no checkpoint to resume: a new run");
                None
            }
        },
        _ => None,
    };
    let epoch = match &resumed {
        Some(c) => c.epoch(),
        None => cfg.params.epoch.unwrap_or_else(wall_epoch),
    };
    let builder = Node::join(session, topics.clone(), service::PLANT, &cfg.instance).await?;
    let torque = builder.subscriber(topics.torque()).await?;
    let goal = builder.subscriber(topics.goal()).await?;
    let control = builder.subscriber(topics.control()).await?;
    let history_key = topics.state_history();
    let queryable = session
        .declare_queryable(history_key.clone())
        .await
        .map_err(|e| anyhow::anyhow!("declare queryable {history_key}: {e}"))?;
    let node = builder.announce().await?;
    node.set_epoch(epoch);
    let state_pub = node.publisher(topics.state()).await?;
    let record_pub = node.record_publisher(topics.record_state()).await?;
    let clock_pub = node.publisher(topics.clock()).await?;
    let dynamics = Liveness::watch(session, topics.alive_any(service::DYNAMICS)).await?;
    let planners = Liveness::watch(session, topics.alive_any(service::PLANNER)).await?;
    let recorded = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let recorded_sub = if cfg.params.wait_for.iter().any(|s| s == service::BRIDGE) {
        Some(record_complete(session, &topics, epoch, recorded.clone()).await?)
    } else {
        None
    };
    let mut io = Io {
        node,
        torque,
        goal,
        control,
        state_pub,
        record_pub,
        admission_pubs: HashMap::new(),
        clock_pub,
        dynamics,
        planners,
        queryable,
        checkpoint: checkpoint_path,
        waited_for: Vec::new(),
        recorded,
        _recorded_sub: recorded_sub,
    };
    tracing::info!(run = topics.run(), epoch, "plant starting");
    let resuming = resumed.is_some();
    let clock = resumed.unwrap_or_else(|| Clock::new(cfg.model.clone(), cfg.params.clone(), epoch));
    let checkpointing = io.checkpoint.is_some();
    let mut plant = Plant::new(clock, topics, &cfg.instance, checkpointing);
    tokio::pin!(shutdown);
    let out = drive(session, &cfg, &mut io, &mut plant, resuming, &mut shutdown).await;
    if out.is_ok() {
        linger(&mut io, &plant, &cfg.params, &mut shutdown).await;
    }
    out
}

/// Watch `event/bridge` for a bridge's `record_complete` of `epoch` (checked like every
/// Event: only the bridge role speaks there), setting `flag`; nothing queues.
async fn record_complete(
    session: &zenoh::Session,
    topics: &wmra_proto::topics::Topics,
    epoch: u64,
    flag: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = topics.event_from(service::BRIDGE);
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            if let Ok(ev) = wmra_bus::decode_sample::<v1::Event>(&sample) {
                if ev.code == wmra_proto::topics::code::RECORD_COMPLETE
                    && wmra_proto::epoch_of(&ev) == epoch
                {
                    flag.store(true, std::sync::atomic::Ordering::Release);
                }
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("declare subscriber {key}: {e}"))
}

/// After the run, keep answering history queries until every service of `wait_for` is done
/// with the run — a bridge once it says `record_complete` (it may be cut off, reconnecting or
/// catching up from the history although its token never went away), any other service once
/// it is alive — at most `history_linger` seconds.
async fn linger(
    io: &mut Io,
    plant: &Plant,
    params: &Params,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) {
    let until = Instant::now() + Duration::from_secs_f64(params.history_linger);
    let mut said = false;
    loop {
        let recorded = io.recorded.load(std::sync::atomic::Ordering::Acquire);
        let missing: Vec<String> = io
            .waited_for
            .iter_mut()
            .filter_map(|(name, live)| {
                live.poll();
                let done = if name == service::BRIDGE {
                    recorded
                } else {
                    live.any()
                };
                (!done).then(|| name.clone())
            })
            .collect();
        if missing.is_empty() || Instant::now() >= until {
            if !missing.is_empty() {
                tracing::warn!(
                    ?missing,
                    "the run is over and {missing:?} did not finish with it within history_linger = {} s: the plant stops serving its history",
                    params.history_linger
                );
            }
            return;
        }
        if !said {
            said = true;
            tracing::info!(
                ?missing,
                "the run is over; serving the step history until {missing:?} is done with it (at most history_linger = {} s)",
                params.history_linger
            );
        }
        tokio::select! {
            _ = shutdown.as_mut() => return,
            q = io.queryable.recv_async() => match q {
                Ok(q) => io.answer_history(plant, q).await,
                Err(_) => return,
            },
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
        }
    }
}

/// Publish a WAITING status saying `what`.
async fn waiting(io: &mut Io, plant: &mut Plant, what: &str) -> anyhow::Result<()> {
    let status = plant.clock_status(v1::ClockPhase::Waiting, what, false);
    io.apply(plant, vec![core::Output::Clock(status)]).await?;
    Ok(())
}

/// The run itself: the waits for the peers before step 0, then the core fed from the bus. One
/// loop serves every phase: biased to the control path (the torque, then operator commands,
/// then timers and peers); goals last, one payload per turn, so a storm on `goal` can never
/// hold a torque back — and after [`CONTROL_BUDGET`] control messages in a row a queued goal
/// goes first, so a storm on the control path cannot hold a goal back either.
async fn drive(
    session: &zenoh::Session,
    cfg: &Config,
    io: &mut Io,
    plant: &mut Plant,
    resuming: bool,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> anyhow::Result<Outcome> {
    let topics = &cfg.topics;
    waiting(io, plant, "waiting for dynamics").await?;
    let startup = Duration::from_secs_f64(cfg.params.startup_timeout);
    tokio::select! {
        _ = shutdown.as_mut() => return Ok(plant.outcome(false, "shutdown before start")),
        up = io.dynamics.wait_any(startup) => {
            if !up? {
                anyhow::bail!(
                    "no dynamics service appeared on {} within startup_timeout = {} s",
                    topics.alive_any(service::DYNAMICS),
                    cfg.params.startup_timeout
                );
            }
        }
    }
    for name in &cfg.params.wait_for {
        let key = topics.alive_any(name);
        let mut live = Liveness::watch(session, key.clone()).await?;
        waiting(io, plant, &format!("waiting for {name}")).await?;
        tokio::select! {
            _ = shutdown.as_mut() => return Ok(plant.outcome(false, "shutdown before start")),
            up = live.wait_any(startup) => {
                if !up? {
                    anyhow::bail!(
                        "wait_for: no {name} appeared on {key} within startup_timeout = {} s",
                        cfg.params.startup_timeout
                    );
                }
            }
        }
        io.waited_for.push((name.clone(), live));
    }
    plant.on(Instant::now(), Input::Dynamics(io.dynamics.alive()));
    if cfg.params.start == StartParam::OnGoal {
        waiting(io, plant, "waiting for the first goal").await?;
    } else {
        let outs = plant.start(Instant::now(), resuming);
        if let Some(end) = io.apply(plant, outs).await? {
            return Ok(end);
        }
    }
    // Consecutive turns the control path (torques, operator commands) was served.
    let mut streak = 0u32;
    loop {
        let outs = if streak >= CONTROL_BUDGET {
            // The control path had its budget: a goal already queued goes first.
            streak = 0;
            io.goal.try_recv_raw().map(|g| goal_input(io, plant, g))
        } else {
            None
        };
        let outs = match outs {
            Some(outs) => outs,
            None => {
                let (outs, control) = next_input(io, plant, shutdown).await?;
                streak = if control { streak + 1 } else { 0 };
                match outs {
                    Some(outs) => outs,
                    None => return Ok(plant.shutdown()),
                }
            }
        };
        if let Some(end) = io.apply(plant, outs).await? {
            return Ok(end);
        }
        if !plant.running() && plant.clock().has_goals() {
            let outs = plant.start(Instant::now(), resuming);
            if let Some(end) = io.apply(plant, outs).await? {
                return Ok(end);
            }
        }
    }
}

/// The control path is served first, but after this many of its messages in a row a goal
/// already queued is taken before the next: no input waits behind it forever.
const CONTROL_BUDGET: u32 = 64;

/// A goal payload: the planners' tokens as they are now, then the goal (a refused payload
/// stands for those its subscription counted behind it).
fn goal_input(
    io: &mut Io,
    plant: &mut Plant,
    g: Result<v1::Goal, wmra_proto::DecodeError>,
) -> Vec<core::Output> {
    let also = g.as_ref().err().map_or(0, |e| io.goal.take_folded_like(e));
    io.planners.poll();
    let now = Instant::now();
    let mut outs = plant.on(now, Input::Planners(io.planners.alive()));
    outs.extend(plant.on(now, Input::Goal(g)));
    if let Some(core::Output::Event(e)) = outs
        .iter_mut()
        .rev()
        .find(|o| matches!(o, core::Output::Event(e) if e.fold.is_some()))
    {
        e.also += also;
    }
    outs
}

/// The next input's outputs (None: the shutdown signal), and whether it came on the control
/// path. Biased: the torque, then operator commands, then timers and peers; goals last.
async fn next_input(
    io: &mut Io,
    plant: &mut Plant,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> anyhow::Result<(Option<Vec<core::Output>>, bool)> {
    let next = plant.next_deadline();
    let running = plant.running();
    Ok(tokio::select! {
        biased;
        _ = shutdown.as_mut() => (None, false),
        c = io.node.recv(&io.torque), if plant.wants_torque() => {
            (Some(plant.on(Instant::now(), Input::Torque(&c?))), true)
        }
        c = io.node.recv(&io.control), if running => {
            (Some(plant.on(Instant::now(), Input::Control(c?))), true)
        }
        _ = sleep_until(next), if next.is_some() => (Some(plant.on(Instant::now(), Input::Tick)), false),
        ch = io.planners.changed(), if plant.has_waiting_goals() => {
            ch?;
            (Some(plant.on(Instant::now(), Input::Planners(io.planners.alive()))), false)
        }
        ch = io.dynamics.changed(), if plant.watches_dynamics() => {
            ch?;
            (Some(plant.on(Instant::now(), Input::Dynamics(io.dynamics.alive()))), false)
        }
        q = io.queryable.recv_async() => {
            if let Ok(q) = q {
                io.answer_history(plant, q).await;
            }
            (Some(Vec::new()), false)
        }
        g = io.goal.recv_raw() => (Some(goal_input(io, plant, g?)), false),
    })
}

/// A run generation from the wall clock (nanoseconds since 1970, never 0): distinct for runs
/// started apart on a run id.
fn wall_epoch() -> u64 {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_nanos() as u64);
    ns.max(1)
}

async fn sleep_until(at: Option<Instant>) {
    match at {
        Some(t) => tokio::time::sleep_until(t).await,
        None => std::future::pending().await,
    }
}

/// One plant step exactly as the plant takes it (tests hold recorded runs against this).
pub fn step_once(
    model: &Chain,
    params: &Params,
    s: &ChainState,
    tau: &Vector5<f64>,
) -> Result<ChainState, wmra_model::dynamics::DynamicsError> {
    plant_step(
        model,
        &params.end_stops(),
        s,
        tau,
        params.dt,
        params.substeps,
    )
}
