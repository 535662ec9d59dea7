//! `wmra run --fused`: the lockstep co-simulation without the bus: the services' own I/O-free
//! cores — the plant's [`Clock`], the planner's [`Planner`], the dynamics service's
//! [`Controller`] — joined by direct calls in the lockstep protocol's order
//! (ARCHITECTURE.md): the goal admitted at step 0, then for each step k: the admissions of
//! step k to the planner, state k and the plans to the dynamics service, its command to the
//! plant, the plant's verdict on it, line k of the record, the plant's end-of-step test, the
//! step to k+1. No rule of a service is restated here: each decision is the call of the core
//! that owns it. Its record is byte-identical to `wmra run`'s and to a multi-process run's for
//! the same options (`tests/fused.rs`).

use std::io::Write;

use wmra_bridge::{Joints, Line};
use wmra_dynamics::Controller;
use wmra_model::Vector3;
use wmra_planner::Planner;
use wmra_plant::{Clock, StepEnd, TorqueVerdict};
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

use crate::embedded::{RunOptions, RunReport};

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
    /// The integrator failed.
    #[error("integration failed at step {step}: {message}")]
    Integration {
        /// Step.
        step: u64,
        /// The integrator's error.
        message: String,
    },
    /// Writing the record failed.
    #[error("writing the record: {0}")]
    Io(#[from] std::io::Error),
}

/// The goal `wmra run` sends: id 1, at step 0, to the default planner.
pub fn run_goal(opts: &RunOptions) -> v1::Goal {
    v1::Goal {
        header: Some(wmra_proto::header("cli/run")),
        id: 1,
        target: Some(wmra_proto::check::to_vec3(opts.goal)),
        duration: opts.duration,
        planner: String::new(),
        options: Some(opts.goal_options),
        start_time: Some(0.0),
        via: opts
            .via
            .iter()
            .map(|v| wmra_proto::check::to_vec3(*v))
            .collect(),
    }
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

/// [`run_to`], also handing every recorded line to `observe` (in step order).
pub fn run_with(
    opts: &RunOptions,
    mut out: Option<&mut dyn Write>,
    mut observe: Option<&mut dyn FnMut(&Line)>,
) -> Result<FusedOutput, FusedError> {
    use wmra_bus::ServiceParams as _;
    let started = std::time::Instant::now();
    let invalid = |e: &dyn std::fmt::Display| FusedError::Invalid(e.to_string());
    let model = &opts.model;
    let topics = Topics::new(&opts.run_id).map_err(|e| invalid(&format!("--run: {e}")))?;
    // As the embedded run starts the plant (`embedded::run_on`).
    let plant_model = if opts.goal_options.ignore_limits {
        model.without_limits()
    } else {
        model.clone()
    };
    let mut plant = opts.plant.clone();
    plant.start = wmra_plant::StartParam::OnGoal;
    plant.stop_at_rest = true;
    plant.validate(&plant_model).map_err(|e| invalid(&e))?;
    opts.planner.validate(model).map_err(|e| invalid(&e))?;
    opts.dynamics.validate(model).map_err(|e| invalid(&e))?;
    let dof = model.dof();
    let mut clock = Clock::new(plant_model, plant, EPOCH);
    let mut planner = Planner::new(wmra_planner::Config {
        topics: topics.clone(),
        instance: wmra_planner::DEFAULT_PLANNER.to_string(),
        model: model.clone(),
        params: opts.planner.clone(),
    });
    let mut controller = Controller::new(wmra_dynamics::Config {
        topics,
        instance: "main".to_string(),
        model: model.clone(),
        params: opts.dynamics.clone(),
    });
    let header = wmra_proto::header_in(&format!("{}/main", service::PLANT), EPOCH);
    // The plant's admission of the goal (it refuses a goal that breaks a field rule).
    clock.admit(&run_goal(opts)).map_err(|e| invalid(&e))?;

    let mut line = Vec::with_capacity(256);
    let mut written = 0u64;
    let mut plans = Vec::new();
    let mut motion_end = None;
    let (success, reason) = loop {
        let k = clock.step();
        // The admissions of step k go to the planner, its results to the dynamics service
        // with state k.
        for (_, a) in clock.admission_messages(&header) {
            for o in planner.on_admission(&a) {
                if let wmra_planner::service::Output::Publish(r)
                | wmra_planner::service::Output::Repeat(r) = o
                {
                    plans.push(r);
                }
            }
        }
        let state = clock.state_message(header.clone());
        let mut outputs = controller.on_state(&state);
        for r in plans.drain(..) {
            outputs.extend(controller.on_plan(&r));
        }
        let mut cmd = None;
        let mut said = Vec::new();
        for o in outputs {
            match o {
                wmra_dynamics::controller::Output::Publish(c) => cmd = Some(c),
                wmra_dynamics::controller::Output::Event(e) => said.push(e.message.to_string()),
            }
        }
        let Some(cmd) = cmd else {
            return Err(FusedError::NoCommand {
                step: k,
                why: if said.is_empty() {
                    "nothing (it waits for a plan)".to_string()
                } else {
                    said.join("; ")
                },
            });
        };
        if motion_end.is_none() {
            // The end of the trajectory the dynamics service follows.
            motion_end = cmd.reference_end_t;
        }
        // The plant's verdict: a refused command gets the safe hold.
        let applied = match clock.check_torque(&cmd) {
            TorqueVerdict::Accept(tau) => tau,
            TorqueVerdict::Refuse(_, hold) => hold,
            TorqueVerdict::Ignore => {
                return Err(FusedError::NoCommand {
                    step: k,
                    why: format!("its command for step {} was not for this step", cmd.step),
                })
            }
        };
        if out.is_some() || observe.is_some() {
            let s = clock.state();
            let l = Line {
                step: k,
                t: clock.t(),
                q: Joints::new(&s.q, dof),
                qd: Joints::new(&s.qd, dof),
                tau: Joints::from_slice(&cmd.tau).ok_or_else(|| FusedError::NoCommand {
                    step: k,
                    why: format!("its command has {} torques", cmd.tau.len()),
                })?,
            };
            if let Some(w) = out.as_mut() {
                line.clear();
                serde_json::to_writer(&mut line, &l).map_err(std::io::Error::other)?;
                line.push(b'\n');
                w.write_all(&line)?;
            }
            if let Some(f) = observe.as_mut() {
                f(&l);
            }
        }
        written += 1;
        if let Some(end) = clock.end_of_step() {
            debug_assert!(!matches!(end, StepEnd::Stopped), "no STOP in a fused run");
            break end.verdict();
        }
        clock
            .advance(&applied)
            .map_err(|e| FusedError::Integration {
                step: k,
                message: e.to_string(),
            })?;
    };
    if let Some(w) = out.as_mut() {
        w.flush()?;
    }
    let state = *clock.state();
    let tool = model.tool_position(&state.q);
    let tool_error = (tool - Vector3::from(opts.goal)).norm();
    let rejection = if success {
        None
    } else {
        clock.rejection_of_latest()
    };
    let report = RunReport {
        outcome: wmra_plant::Outcome {
            last_step: clock.step(),
            t: clock.t(),
            success,
            reason,
            missed_deadlines: 0,
            final_state: state,
            rejection: rejection.clone(),
        },
        tool,
        tool_error,
        wall_seconds: started.elapsed().as_secs_f64(),
        recorded_steps: written,
        rejection: rejection.map(|(code, reason)| format!("{reason} ({code})")),
    };
    Ok(FusedOutput { report, motion_end })
}

/// Run `opts` fused, writing `opts.record` when set.
pub fn run(opts: &RunOptions) -> anyhow::Result<RunReport> {
    use anyhow::Context as _;
    match &opts.record {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("--record {}", path.display()))?;
            let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
            let r = run_to(opts, Some(&mut w))?;
            w.into_inner()
                .map_err(|e| e.into_error())
                .and_then(|f| f.sync_data())
                .with_context(|| format!("--record {}", path.display()))?;
            Ok(r)
        }
        None => Ok(run_to(opts, None)?),
    }
}
