//! `wmra run --fused`: the lockstep co-simulation without the bus: the four services' own
//! I/O-free cores — the plant's [`Plant`], the planner's [`Planner`], the dynamics service's
//! [`Controller`], the bridge's [`BridgeCore`] (when a record is written or lines observed) —
//! joined by an in-memory hand-over in the lockstep protocol's order (ARCHITECTURE.md): the
//! goal to the plant, then for each step k the plant's outputs (the admissions of step k to the
//! planner; state k to the dynamics service, with the plans, and to the bridge), the dynamics
//! service's command to the bridge and the plant, whose outputs are step k+1's, until its end
//! (its FINISHED status to the bridge, which closes the record). No rule of a service is
//! restated here: each decision is the call of the core that owns it. Its record is
//! byte-identical to `wmra run`'s and to a multi-process run's for the same options
//! (`tests/fused.rs`).

use std::io::Write;

use wmra_bridge::core::{Core as BridgeCore, Input as BridgeInput, Output as BridgeOutput};
use wmra_bridge::{Line, Recorder};
use wmra_dynamics::Controller;
use wmra_model::Vector3;
use wmra_planner::Planner;
use wmra_plant::{Clock, Input, Output as PlantOutput, Plant};
use wmra_proto::topics::{service, Topics};

use crate::embedded::{run_goal, RunOptions, RunReport};

/// Why a fused run could not run (a run that ran and failed is a [`RunReport`] with
/// `outcome.success == false`).
#[derive(Debug, thiserror::Error)]
pub enum FusedError {
    /// A parameter or the goal is out of bounds.
    #[error("{0}")]
    Invalid(String),
    /// The dynamics service answered a state with no command (e.g. a non-finite torque: the
    /// bus run would stall on it); its Event says why.
    #[error("step {step}: the dynamics service published no command: {why}")]
    NoCommand {
        /// Step.
        step: u64,
        /// The dynamics service's Event, or what it did instead.
        why: String,
    },
    /// The record misses a step (the bridge's words).
    #[error("the record is incomplete: {0}")]
    Incomplete(String),
    /// Writing the record failed.
    #[error("writing the record: {0}")]
    Io(#[from] std::io::Error),
}

/// A fused run's report, and what a sweep wants besides.
#[derive(Debug, Clone)]
pub struct FusedOutput {
    /// As `wmra run` reports it.
    pub report: RunReport,
    /// End of the planned motion, sim s (None: the goal was rejected).
    pub motion_end: Option<f64>,
}

/// Run `opts` fused, writing the JSONL record to `out` when given (`opts.record` is not
/// opened: see [`run`]).
pub fn run_to(opts: &RunOptions, out: Option<&mut dyn Write>) -> Result<RunReport, FusedError> {
    run_with(opts, out, None).map(|o| o.report)
}

/// The plant's epoch in a fused run (the bus run's is the wall clock's: it never reaches the
/// record).
const EPOCH: u64 = 1;

/// What the fused loop hands on besides the plant's own step: each is what the bus would
/// carry to the bridge (its ClockStatus, state k, the command of step k), in protocol order.
#[derive(Debug, Clone, Copy)]
pub enum Hand<'a> {
    /// A ClockStatus of the plant's.
    Clock(&'a wmra_proto::v1::ClockStatus),
    /// State k.
    State(&'a wmra_proto::valid::StateView),
    /// The dynamics service's command for step k.
    Torque(&'a wmra_proto::valid::TorqueView),
}

/// Where the fused loop stands after [`Loop::answer`].
#[derive(Debug)]
pub enum Turn {
    /// State k is out and answered ([`Loop::state`], [`Loop::command`]): [`Loop::advance`]
    /// steps to k+1.
    Answered,
    /// The plant ended the run.
    Ended(Box<wmra_plant::Outcome>),
}

/// The planner, dynamics and plant cores joined in the lockstep protocol's order, one step at a
/// time: [`Loop::answer`] hands state k to the dynamics service (with the plans of step k's
/// admissions) and takes its command; [`Loop::advance`] gives the command to the plant, which
/// steps to k+1. What [`run_with`] loops over and what the closed-loop FMU steps. Cloning it
/// clones the whole co-simulation (an FMU state).
#[derive(Debug, Clone)]
pub struct Loop {
    plant: Plant,
    planner: Planner,
    controller: Controller,
    plans: Vec<wmra_proto::v1::PlanResult>,
    pending: Vec<PlantOutput>,
    outputs: Vec<wmra_dynamics::controller::Output>,
    command: Option<wmra_proto::valid::TorqueView>,
    motion_end: Option<f64>,
    topics: Topics,
    now: tokio::time::Instant,
}

impl Loop {
    /// The cores of `opts` (validated as the services validate their parameters), the goal
    /// admitted by the plant, state 0 out.
    pub fn new(opts: &RunOptions) -> Result<Self, FusedError> {
        use wmra_bus::ServiceParams as _;
        let invalid = |e: &dyn std::fmt::Display| FusedError::Invalid(e.to_string());
        let model = &opts.model;
        let topics = Topics::new(&opts.run_id).map_err(|e| invalid(&format!("--run: {e}")))?;
        // The plant as the embedded run starts it.
        let plant_model = opts.plant_model();
        let plant = opts.plant_params();
        plant.validate(&plant_model).map_err(|e| invalid(&e))?;
        opts.planner.validate(model).map_err(|e| invalid(&e))?;
        opts.dynamics.validate(model).map_err(|e| invalid(&e))?;
        let clock = Clock::new(plant_model, plant, EPOCH);
        let mut plant = Plant::new(clock, topics.clone(), "main", false).without_history();
        let planner = Planner::new(wmra_planner::Config {
            topics: topics.clone(),
            instance: wmra_planner::DEFAULT_PLANNER.to_string(),
            model: model.clone(),
            params: opts.planner.clone(),
        });
        let controller = Controller::new(wmra_dynamics::Config {
            topics: topics.clone(),
            instance: "main".to_string(),
            model: model.clone(),
            params: opts.dynamics.clone(),
        });
        // The fused run has no wall clock to wait on: every input happens at one instant.
        let now = tokio::time::Instant::now();
        // The plant's admission of the goal (it refuses a goal that breaks a field rule), its
        // planner alive.
        let alive = std::collections::BTreeSet::from([
            topics.alive(service::PLANNER, wmra_planner::DEFAULT_PLANNER)
        ]);
        plant.on(now, Input::Planners(&alive));
        for o in plant.on(now, Input::Goal(Ok(run_goal(opts)))) {
            if let PlantOutput::Event(e) = o {
                if e.code == "goal_refused" {
                    return Err(FusedError::Invalid(e.message));
                }
            }
        }
        let pending = plant.start(now, false);
        Ok(Self {
            plant,
            planner,
            controller,
            plans: Vec::new(),
            pending,
            outputs: Vec::new(),
            command: None,
            motion_end: None,
            topics,
            now,
        })
    }

    /// The plant's outputs of the step in order: the admissions of step k go to the planner,
    /// its results to the dynamics service with state k, whose command comes back; the end,
    /// when it comes, is last. `hand` gets what the bridge would (a ClockStatus, state k,
    /// the command).
    pub fn answer(
        &mut self,
        hand: &mut dyn FnMut(Hand<'_>) -> Result<(), FusedError>,
    ) -> Result<Turn, FusedError> {
        // The state is read where it lies (it is moved only to a bridge).
        let (mut state_at, mut end_at) = (None, None);
        for (i, o) in self.pending.iter().enumerate() {
            match o {
                PlantOutput::Admission { msg, .. } => {
                    for o in self.planner.on_admission(msg) {
                        if let wmra_planner::service::Output::Publish(r)
                        | wmra_planner::service::Output::Repeat(r) = o
                        {
                            self.plans.push(r);
                        }
                    }
                }
                PlantOutput::State(_) => state_at = Some(i),
                PlantOutput::Clock(c) => hand(Hand::Clock(c))?,
                PlantOutput::End(_) => {
                    end_at = Some(i);
                    break;
                }
                _ => {}
            }
        }
        if let Some(i) = end_at {
            if let PlantOutput::End(outcome) = self.pending.swap_remove(i) {
                return Ok(Turn::Ended(outcome));
            }
        }
        let Some(PlantOutput::State(state)) = state_at.map(|i| &self.pending[i]) else {
            return Err(FusedError::NoCommand {
                step: self.plant.clock().step(),
                why: "the plant published no state".to_string(),
            });
        };
        let k = state.step;
        self.outputs.clear();
        self.controller.on_state_view_into(state, &mut self.outputs);
        for r in self.plans.drain(..) {
            self.outputs.extend(self.controller.on_plan(&r));
        }
        // The state goes to the bridge too (as on the bus, where both subscribe to it).
        hand(Hand::State(state))?;
        // The command comes first, its Events (an effort warning) after it.
        let mut answer = self.outputs.drain(..);
        let cmd = match answer.next() {
            Some(wmra_dynamics::controller::Output::Publish(c)) => c,
            first => {
                let said: Vec<String> = first
                    .into_iter()
                    .chain(answer)
                    .filter_map(|o| match o {
                        wmra_dynamics::controller::Output::Event(e) => Some(e.message.to_string()),
                        wmra_dynamics::controller::Output::Publish(_) => None,
                    })
                    .collect();
                return Err(FusedError::NoCommand {
                    step: k,
                    why: if said.is_empty() {
                        "nothing (it waits for a plan)".to_string()
                    } else {
                        said.join("; ")
                    },
                });
            }
        };
        drop(answer);
        if self.motion_end.is_none() {
            // The end of the trajectory the dynamics service follows.
            self.motion_end = cmd.reference_end_t;
        }
        hand(Hand::Torque(&cmd))?;
        self.command = Some(cmd);
        Ok(Turn::Answered)
    }

    /// The plant's verdict on the command of the step (a refused one gets the safe hold), its
    /// end-of-step test and its step to k+1 (after [`Loop::answer`] said `Answered`).
    pub fn advance(&mut self) -> Result<(), FusedError> {
        let k = self.plant.clock().step();
        let Some(cmd) = self.command.as_ref() else {
            return Err(FusedError::NoCommand {
                step: k,
                why: "the step was not answered".to_string(),
            });
        };
        self.pending.clear();
        self.plant
            .on_into(self.now, Input::Command(cmd), &mut self.pending);
        if self.plant.clock().step() == k
            && !self
                .pending
                .iter()
                .any(|o| matches!(o, PlantOutput::End(_)))
        {
            let why = self
                .pending
                .iter()
                .find_map(|o| match o {
                    PlantOutput::Event(e) => Some(e.message.clone()),
                    _ => None,
                })
                .unwrap_or_else(|| "the plant did not take it".to_string());
            return Err(FusedError::NoCommand { step: k, why });
        }
        Ok(())
    }

    /// The plant's current state (state k after [`Loop::answer`]; the final state once ended).
    pub fn state(&self) -> &wmra_model::chain::integrator::ChainState {
        self.plant.clock().state()
    }

    /// The plant's current step.
    pub fn step(&self) -> u64 {
        self.plant.clock().step()
    }

    /// The latest command (of step k after [`Loop::answer`]).
    pub fn command(&self) -> Option<&wmra_proto::valid::TorqueView> {
        self.command.as_ref()
    }

    /// End of the planned motion, sim s, once the dynamics service follows it.
    pub fn motion_end(&self) -> Option<f64> {
        self.motion_end
    }
}

/// [`run_to`], also handing every recorded line to `observe` (in step order).
pub fn run_with(
    opts: &RunOptions,
    mut out: Option<&mut dyn Write>,
    mut observe: Option<&mut dyn FnMut(&Line)>,
) -> Result<FusedOutput, FusedError> {
    let started = std::time::Instant::now();
    let model = &opts.model;
    let mut fused = Loop::new(opts)?;
    let now = fused.now;
    // The bridge, when anything is recorded or observed: its recorder pairs each state with
    // the torque held over it and writes the lines, as on the bus.
    let observing = observe.is_some();
    let mut bridge = (out.is_some() || observing).then(|| {
        // No time passes in a fused run: the bridge's waits never come due.
        let never = std::time::Duration::from_secs(86_400 * 365);
        let timing = wmra_bridge::core::Timing {
            finish_timeout: std::time::Duration::ZERO,
            linger: std::time::Duration::ZERO,
            idle: never,
            refetch: never,
        };
        let recorder = Recorder::new(out.take(), opts.bridge.max_pending_steps);
        BridgeCore::new(
            fused.topics.clone(),
            model.dof(),
            timing,
            recorder,
            observing,
            1,
            now,
        )
    });
    let mut from_bridge = Vec::new();
    let mut written = 0u64;
    let outcome = {
        let mut hand = |h: Hand<'_>| -> Result<(), FusedError> {
            let Some(b) = bridge.as_mut() else {
                return Ok(());
            };
            let input = match h {
                Hand::Clock(c) => BridgeInput::Clock(Ok(c.clone())),
                Hand::State(s) => BridgeInput::StateView(s.clone()),
                Hand::Torque(c) => BridgeInput::TorqueView(c.clone()),
            };
            b.on_into(now, input, &mut from_bridge)?;
            bridge_outputs(&mut from_bridge, &mut observe)
        };
        loop {
            match fused.answer(&mut hand)? {
                Turn::Ended(outcome) => break *outcome,
                Turn::Answered => {
                    written += 1;
                    fused.advance()?;
                }
            }
        }
    };
    if let Some(mut b) = bridge {
        let (mut outputs, writer) = b.close(Some(outcome.last_step))?;
        bridge_outputs(&mut outputs, &mut observe)?;
        if let Some(w) = writer {
            w.flush()?;
        }
        // A record that misses a step is a failure, as the bridge's on the bus.
        let (first, last) = (
            b.recorder().first(),
            b.recorder().last().map(|r| r.state.step),
        );
        if let Some(why) = wmra_bridge::completeness(
            first,
            last,
            Some(outcome.last_step),
            b.counts().steps_missing,
            false,
        ) {
            return Err(FusedError::Incomplete(why));
        }
        written = b.recorder().steps_written();
    }
    let state = outcome.final_state;
    let tool = model.tool_position(&state.q);
    let tool_error = (tool - Vector3::from(opts.goal)).norm();
    let rejection = outcome.rejection.clone();
    let report = RunReport {
        outcome,
        tool,
        tool_error,
        wall_seconds: started.elapsed().as_secs_f64(),
        recorded_steps: written,
        rejection: rejection.map(|(code, reason)| format!("{reason} ({code})")),
    };
    Ok(FusedOutput {
        report,
        motion_end: fused.motion_end,
    })
}

/// Hand the bridge's completed lines to `observe`; the bridge never asks a fused run's plant
/// for its history (every state and torque reach it in order).
fn bridge_outputs(
    outputs: &mut Vec<BridgeOutput>,
    observe: &mut Option<&mut dyn FnMut(&Line)>,
) -> Result<(), FusedError> {
    for o in outputs.drain(..) {
        match o {
            BridgeOutput::Step(r) => {
                if let Some(f) = observe.as_mut() {
                    f(&r.line());
                }
            }
            BridgeOutput::Fetch { from } => {
                return Err(FusedError::Incomplete(format!(
                    "the bridge is missing steps from {from} on"
                )))
            }
            BridgeOutput::Event(e) if e.severity == wmra_proto::v1::Severity::Error => {
                return Err(FusedError::Incomplete(e.message));
            }
            _ => {}
        }
    }
    Ok(())
}

/// Run `opts` fused, writing `opts.record` and `opts.mcap` (on a thread of its own, fed every
/// line as the bridge completes it) when set.
pub fn run(opts: &RunOptions) -> anyhow::Result<RunReport> {
    use anyhow::Context as _;
    let mut mcap = match &opts.mcap {
        Some(path) => Some(
            wmra_bridge::mcap::McapFile::create(path, &opts.model)
                .with_context(|| format!("--mcap {}", path.display()))?,
        ),
        None => None,
    };
    let mut mcap_error = None;
    let mut feed = |l: &Line| {
        if let (Some(m), None) = (mcap.as_mut(), &mcap_error) {
            if let Err(e) = m.line(l) {
                mcap_error = Some(e);
            }
        }
    };
    let observe: Option<&mut dyn FnMut(&Line)> = match opts.mcap {
        Some(_) => Some(&mut feed),
        None => None,
    };
    let report = match &opts.record {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("--record {}", path.display()))?;
            let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
            let r = run_with(opts, Some(&mut w), observe)?.report;
            w.into_inner()
                .map_err(|e| e.into_error())
                .and_then(|f| f.sync_data())
                .with_context(|| format!("--record {}", path.display()))?;
            r
        }
        None if observe.is_some() => run_with(opts, None, observe)?.report,
        None => run_to(opts, None)?,
    };
    if let (Some(m), Some(path)) = (mcap, &opts.mcap) {
        let done = match mcap_error {
            Some(e) => Err(e),
            None => m.finish(),
        };
        done.with_context(|| format!("--mcap {}", path.display()))?;
    }
    Ok(report)
}
