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
pub mod faults;
pub mod goals;
pub mod history;
mod io;
pub mod params;

use std::collections::HashMap;
use std::future::Future;
use std::time::Duration;

use tokio::time::Instant;
use wmra_bus::{EventSpec, Liveness, Node, ServiceConfig, ServiceParams};
use wmra_model::chain::integrator::{plant_step, ChainState};
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_proto::topics::service;
use wmra_proto::v1;

pub use args::{main, Args};
pub use checkpoint::{Checkpoint, CheckpointError};
pub use clock::{Clock, StepEnd, TorqueVerdict};
pub use goals::WaitingGoals;
use io::Io;
pub use params::{ClockModeParam, Params, StartParam};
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
    /// The last state published (slot 4 is 0 at 4 DOF).
    pub final_state: ChainState,
    /// When the run ended because the latest goal was rejected: its `(code, reason)`.
    pub rejection: Option<(String, String)>,
}

/// What happened while waiting for the torque of the current step.
enum Wait {
    Torque(Vector5<f64>),
    Shutdown,
    /// No torque within `step_timeout`: the reason.
    GaveUp(String),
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
    let clock_pub = node.publisher(topics.clock()).await?;
    let dynamics = Liveness::watch(session, topics.alive_any(service::DYNAMICS)).await?;
    let planners = Liveness::watch(session, topics.alive_any(service::PLANNER)).await?;
    let mut io = Io {
        node,
        torque,
        goal,
        control,
        state_pub,
        admission_pubs: HashMap::new(),
        clock_pub,
        dynamics,
        planners,
        waiting: WaitingGoals::default(),
        history: history::History::new(
            usize::try_from(cfg.params.history_steps).unwrap_or(usize::MAX),
            cfg.model.dof(),
        ),
        queryable,
        checkpoint: checkpoint_path,
        waited_for: Vec::new(),
        faults: faults::PlantFaults::new(&cfg.params.faults),
    };
    tracing::info!(run = topics.run(), epoch, "plant starting");
    let resuming = resumed.is_some();
    let mut clock =
        resumed.unwrap_or_else(|| Clock::new(cfg.model.clone(), cfg.params.clone(), epoch));
    tokio::pin!(shutdown);
    let out = steps(session, &cfg, &mut io, &mut clock, resuming, &mut shutdown).await;
    if out.is_ok() {
        linger(&mut io, &cfg.params, &mut shutdown).await;
    }
    out
}

/// After the run: while a service of `wait_for` (a restarting recorder) is not alive, keep
/// answering history queries, at most `history_linger` seconds.
async fn linger(
    io: &mut Io,
    params: &Params,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) {
    let until = Instant::now() + Duration::from_secs_f64(params.history_linger);
    let mut said = false;
    loop {
        let missing: Vec<String> = io
            .waited_for
            .iter_mut()
            .filter_map(|(name, live)| {
                live.poll();
                (!live.any()).then(|| name.clone())
            })
            .collect();
        if missing.is_empty() || Instant::now() >= until {
            if !missing.is_empty() {
                tracing::warn!(
                    ?missing,
                    "the run is over and {missing:?} did not come back within history_linger = {} s: the plant stops serving its history",
                    params.history_linger
                );
            }
            return;
        }
        if !said {
            said = true;
            tracing::info!(
                ?missing,
                "the run is over; serving the step history until {missing:?} is back (at most history_linger = {} s)",
                params.history_linger
            );
        }
        tokio::select! {
            _ = shutdown.as_mut() => return,
            q = io.queryable.recv_async() => match q {
                Ok(q) => io.answer_history(q).await,
                Err(_) => return,
            },
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
        }
    }
}

/// The run itself: the waits before step 0, then the step loop.
async fn steps(
    session: &zenoh::Session,
    cfg: &Config,
    io: &mut Io,
    clock: &mut Clock,
    resuming: bool,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> anyhow::Result<Outcome> {
    let topics = cfg.topics.clone();
    let io = &mut *io;
    let clock = &mut *clock;

    // Waiting: for a dynamics instance, then (start = on_goal) for the first goal.
    io.publish_clock(
        clock,
        v1::ClockPhase::Waiting,
        "waiting for dynamics",
        false,
    )
    .await?;
    let startup = Duration::from_secs_f64(cfg.params.startup_timeout);
    tokio::select! {
        _ = shutdown.as_mut() => return Ok(ended(clock, false, "shutdown before start")),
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
        io.publish_clock(
            clock,
            v1::ClockPhase::Waiting,
            &format!("waiting for {name}"),
            false,
        )
        .await?;
        tokio::select! {
            _ = shutdown.as_mut() => return Ok(ended(clock, false, "shutdown before start")),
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
    if cfg.params.start == StartParam::OnGoal {
        io.publish_clock(
            clock,
            v1::ClockPhase::Waiting,
            "waiting for the first goal",
            false,
        )
        .await?;
        while !clock.has_goals() {
            let next = io.waiting.next_deadline();
            tokio::select! {
                biased;
                _ = shutdown.as_mut() => return Ok(ended(clock, false, "shutdown before the first goal")),
                ch = io.planners.changed(), if !io.waiting.is_empty() => { ch?; io.settle_waiting(clock).await; }
                _ = sleep_until(next), if next.is_some() => io.settle_waiting(clock).await,
                q = io.queryable.recv_async() => { if let Ok(q) = q { io.answer_history(q).await; } }
                g = io.goal.recv_raw() => { let g = g?; io.on_goal_payload(clock, g).await; }
            }
        }
    }
    let started = if resuming {
        format!("resumed from its checkpoint at step {}", clock.step())
    } else {
        "started".to_string()
    };
    io.publish_clock(clock, v1::ClockPhase::Running, &started, false)
        .await?;
    io.faults.skip_before(clock.step());
    let every = cfg.params.checkpoint_every;

    let realtime = cfg.params.mode == ClockModeParam::Realtime;
    let dt = cfg.params.dt;
    let wall_start = Instant::now();
    let mut held = clock.hold_torque();
    loop {
        let k = clock.step();
        if k.is_multiple_of(every) {
            io.save_checkpoint(clock).await;
        }
        io.publish_state(clock).await?;
        let tau = if realtime {
            let deadline = wall_start + Duration::from_secs_f64(dt * (k + 1) as f64);
            match wait_realtime(io, clock, deadline, shutdown).await? {
                Some(Wait::Torque(t)) => {
                    held = t;
                    t
                }
                Some(Wait::Shutdown) => return Ok(ended(clock, false, "shutdown")),
                Some(Wait::GaveUp(reason)) => return Ok(ended(clock, false, &reason)),
                None => {
                    clock.count_missed_deadline();
                    // The Event is folded by the bus (one a second per code). The ClockStatus
                    // (which carries the count) goes out at the 1st, 2nd, 4th, ... miss: the
                    // clock topic has no folding, and one status per miss would flood it.
                    io.node
                        .event(
                            EventSpec::warn(
                                "deadline_missed",
                                format!(
                                    "no torque for step {k} by its deadline: holding the last one ({} missed so far)",
                                    clock.missed_deadlines()
                                ),
                            )
                            .at(k, clock.t())
                            .folded(),
                        )
                        .await;
                    if clock.missed_deadlines().is_power_of_two() {
                        io.publish_clock(clock, v1::ClockPhase::Running, "deadline missed", false)
                            .await?;
                    }
                    held
                }
            }
        } else {
            match wait_lockstep(io, clock, shutdown).await? {
                Wait::Torque(t) => t,
                Wait::Shutdown => return Ok(ended(clock, false, "shutdown")),
                Wait::GaveUp(reason) => {
                    io.node
                        .event(EventSpec::error("run_abandoned", reason.clone()).at(k, clock.t()))
                        .await;
                    io.publish_clock(clock, v1::ClockPhase::Finished, &reason, false)
                        .await?;
                    return Ok(ended(clock, false, &reason));
                }
            }
        };
        io.history.on_torque(k, &tau);
        if let Some(f) = io
            .faults
            .take(k, |f| matches!(f, faults::Kind::DelayTorque(_)))
        {
            if let faults::Kind::DelayTorque(ms) = f.kind {
                io.fault_event(&f, clock).await;
                tokio::time::sleep(Duration::from_millis(ms)).await;
            }
        }
        io.report_rejection(clock).await;

        if let Some(end) = clock.end_of_step() {
            let (success, reason) = end.verdict();
            io.publish_clock(clock, v1::ClockPhase::Finished, &reason, success)
                .await?;
            if matches!(end, StepEnd::Finished(..)) {
                io.node
                    .event(if success {
                        EventSpec::info("run_finished", reason.clone()).at(k, clock.t())
                    } else {
                        EventSpec::error("run_failed", reason.clone()).at(k, clock.t())
                    })
                    .await;
            }
            return Ok(ended(clock, success, &reason));
        }
        if let Err(e) = clock.advance(&tau) {
            let reason = format!("integration failed at step {k}: {e}");
            io.node
                .event(EventSpec::error("integration_failed", reason.clone()).at(k, clock.t()))
                .await;
            io.publish_clock(clock, v1::ClockPhase::Finished, &reason, false)
                .await?;
            return Ok(ended(clock, false, &reason));
        }
    }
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

fn ended(clock: &Clock, success: bool, reason: &str) -> Outcome {
    Outcome {
        last_step: clock.step(),
        t: clock.t(),
        success,
        reason: reason.to_string(),
        missed_deadlines: clock.missed_deadlines(),
        final_state: *clock.state(),
        rejection: if success {
            None
        } else {
            clock.rejection_of_latest()
        },
    }
}

/// Take a torque command for the current step (checked; a refused one gives the safe hold).
async fn accept(io: &Io, clock: &mut Clock, cmd: &v1::TorqueCommand) -> Option<Vector5<f64>> {
    match clock.check_torque(cmd) {
        TorqueVerdict::Accept(tau) => Some(tau),
        TorqueVerdict::Ignore => {
            // Another step's or another run's: counted (rate-limited), never applied.
            io.node
                .event(
                    EventSpec::info(
                        "torque_ignored",
                        format!(
                            "TorqueCommand for step {} of epoch {} ignored: the plant waits for step {} of epoch {}",
                            cmd.step,
                            wmra_proto::epoch_of(cmd),
                            clock.step(),
                            io.node.epoch()
                        ),
                    )
                    .folded(),
                )
                .await;
            None
        }
        TorqueVerdict::Refuse(reason, hold) => {
            io.node
                .event(
                    EventSpec::error(
                        "torque_refused",
                        format!("{reason}; applying the safe hold (gravity compensation + brake) for this step"),
                    )
                    .at(clock.step(), clock.t()),
                )
                .await;
            Some(hold)
        }
    }
}

async fn handle_control(io: &mut Io, clock: &mut Clock, c: v1::ClockControl) -> anyhow::Result<()> {
    match v1::ControlCommand::try_from(c.command) {
        Ok(v1::ControlCommand::Pause) => {
            clock.set_user_pause(true);
            io.publish_clock(
                clock,
                v1::ClockPhase::Paused,
                "paused by a PAUSE command",
                false,
            )
            .await?;
        }
        Ok(v1::ControlCommand::Resume) => {
            clock.set_user_pause(false);
            io.publish_clock(
                clock,
                v1::ClockPhase::Running,
                "resumed by a RESUME command",
                false,
            )
            .await?;
        }
        Ok(v1::ControlCommand::Stop) => clock.request_stop(),
        _ => {
            io.node
                .event(EventSpec::refusal(
                    "control_refused",
                    format!(
                        "ClockControl.command = {} is not one of 1 (pause), 2 (resume), 3 (stop)",
                        c.command
                    ),
                ))
                .await;
        }
    }
    Ok(())
}

/// Lockstep: wait for the torque of the current step, pausing while no dynamics is alive,
/// re-sending the state after `peer_timeout`, and holding while paused by a command.
async fn wait_lockstep(
    io: &mut Io,
    clock: &mut Clock,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> anyhow::Result<Wait> {
    let k = clock.step();
    let timeout = Duration::from_secs_f64(clock.params().peer_timeout);
    let step_timeout = clock.params().step_timeout;
    let give_up = Instant::now() + Duration::from_secs_f64(step_timeout);
    let mut deadline = Instant::now() + timeout;
    let mut resent = 0u32;
    let mut peer_paused = false;
    let mut tau: Option<Vector5<f64>> = None;
    loop {
        if let Some(t) = tau {
            if !clock.user_paused() {
                return Ok(Wait::Torque(t));
            }
        }
        let next_goal = io.waiting.next_deadline();
        // Biased: the control path first (the torque, then operator commands, then the
        // peers and timers); goals last, one payload per turn, so a storm on `goal` can
        // never hold a torque back.
        tokio::select! {
            biased;
            _ = shutdown.as_mut() => return Ok(Wait::Shutdown),
            c = io.node.recv(&io.torque), if tau.is_none() => {
                let c = c?;
                let ours = c.step == k && wmra_proto::epoch_of(&c) == clock.epoch();
                let drop = if ours { io.faults.take(k, |f| matches!(f, faults::Kind::DropTorque)) } else { None };
                match drop {
                    Some(f) => io.fault_event(&f, clock).await,
                    None => tau = accept(io, clock, &c).await,
                }
            }
            c = io.node.recv(&io.control) => { let c = c?; handle_control(io, clock, c).await?; }
            _ = tokio::time::sleep_until(give_up), if tau.is_none() => {
                let alive: Vec<&String> = io.dynamics.alive().iter().collect();
                return Ok(Wait::GaveUp(format!(
                    "no torque for step {k} on {} within step_timeout = {step_timeout} s (dynamics alive: {alive:?}): the run is abandoned",
                    io.node.topics().torque()
                )));
            }
            ch = io.planners.changed(), if !io.waiting.is_empty() => { ch?; io.settle_waiting(clock).await; }
            _ = sleep_until(next_goal), if next_goal.is_some() => io.settle_waiting(clock).await,
            ch = io.dynamics.changed() => {
                ch?;
                if !io.dynamics.any() && !peer_paused && tau.is_none() {
                    peer_paused = true;
                    let msg = format!("dynamics went silent (its liveliness token disappeared) while step {k} waited for its torque: sim time paused at t = {:.6} s", clock.t());
                    io.node.event(EventSpec::warn("peer_lost", msg.clone()).at(k, clock.t())).await;
                    io.publish_clock(clock, v1::ClockPhase::Paused, &msg, false).await?;
                } else if io.dynamics.any() && peer_paused {
                    peer_paused = false;
                    let msg = format!("dynamics is back: resuming at step {k}");
                    io.node.event(EventSpec::info("peer_back", msg.clone()).at(k, clock.t())).await;
                    io.publish_clock(clock, v1::ClockPhase::Running, &msg, false).await?;
                    io.publish_state(clock).await?;
                    deadline = Instant::now() + timeout;
                }
            }
            _ = tokio::time::sleep_until(deadline), if tau.is_none() => {
                deadline = Instant::now() + timeout;
                if !peer_paused {
                    resent += 1;
                    // Folded by the bus (one a second per code), as every repeated Event.
                    io.node.event(EventSpec::warn("torque_timeout",
                        format!("no torque for step {k} after {:.3} s (peer_timeout): re-sending the state ({resent} time(s))", timeout.as_secs_f64() * f64::from(resent))).at(k, clock.t()).folded()).await;
                    io.publish_state(clock).await?;
                }
            }
            q = io.queryable.recv_async() => { if let Ok(q) = q { io.answer_history(q).await; } }
            g = io.goal.recv_raw() => { let g = g?; io.on_goal_payload(clock, g).await; }
        }
    }
}

/// Realtime: collect the torque of the current step until its wall-clock deadline.
/// `Ok(None)`: the deadline passed first.
async fn wait_realtime(
    io: &mut Io,
    clock: &mut Clock,
    deadline: Instant,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> anyhow::Result<Option<Wait>> {
    let mut tau: Option<Vector5<f64>> = None;
    loop {
        let next_goal = io.waiting.next_deadline();
        tokio::select! {
            biased;
            _ = shutdown.as_mut() => return Ok(Some(Wait::Shutdown)),
            c = io.node.recv(&io.torque), if tau.is_none() => {
                let c = c?;
                tau = accept(io, clock, &c).await;
            }
            c = io.node.recv(&io.control) => { let c = c?; handle_control(io, clock, c).await?; }
            _ = tokio::time::sleep_until(deadline) => {
                return Ok(tau.map(Wait::Torque));
            }
            ch = io.planners.changed(), if !io.waiting.is_empty() => { ch?; io.settle_waiting(clock).await; }
            _ = sleep_until(next_goal), if next_goal.is_some() => io.settle_waiting(clock).await,
            q = io.queryable.recv_async() => { if let Ok(q) = q { io.answer_history(q).await; } }
            g = io.goal.recv_raw() => { let g = g?; io.on_goal_payload(clock, g).await; }
        }
    }
}

/// The state message for `s` at `step` on `model`: `q`, `qd` of the chain's `dof` entries,
/// the tool position from the chain's kinematics.
pub fn state_message(
    model: &Chain,
    header: v1::Header,
    step: u64,
    t: f64,
    s: &ChainState,
    admitted: Vec<v1::AdmittedGoal>,
) -> v1::JointState {
    let dof = model.dof();
    let tool = model.tool_position(&s.q);
    v1::JointState {
        header: Some(header),
        step,
        t,
        q: s.q.iter().take(dof).copied().collect(),
        qd: s.qd.iter().take(dof).copied().collect(),
        tool: Some(wmra_proto::check::to_vec3([tool.x, tool.y, tool.z])),
        admitted_goals: admitted,
        applied_tau: Vec::new(),
        latest_goal: None,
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
