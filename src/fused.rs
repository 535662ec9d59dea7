//! `wmra run --fused`: the lockstep co-simulation without the bus. The same pure cores the
//! services run — the planner's `plan`, the trajectory codec, the dynamics service's active
//! trajectory and `computed_torque`, the plant's torque check, safe hold, end-of-run test and
//! RK4 `step_once` — driven by one loop in the lockstep protocol's order (ARCHITECTURE.md):
//! admission at step 0, then for each step k: the command for state k, the plant's verdict on
//! it, line k of the record, the end-of-run test, the step to k+1. Its record is byte-identical
//! to `wmra run`'s and to a multi-process run's for the same options (`tests/fused.rs`), at
//! about a million steps per second.

use std::io::Write;

use wmra_bridge::{Joints, Line};
use wmra_dynamics::{computed_torque, Gains, Reference};
use wmra_model::chain::integrator::ChainState;
use wmra_model::chain::Chain;
use wmra_model::trajectory::Trajectory;
use wmra_model::{Vector3, Vector5};
use wmra_proto::codec::{trajectory_from_proto, trajectory_to_proto};
use wmra_proto::v1;

use crate::embedded::{RunOptions, RunReport};

/// Why a fused run could not run (a run that ran and failed is a [`RunReport`] with
/// `outcome.success == false`).
#[derive(Debug, thiserror::Error)]
pub enum FusedError {
    /// A parameter or the goal is out of bounds.
    #[error("{0}")]
    Invalid(String),
    /// The controller produced a non-finite command (the bus run would stall on it).
    #[error("step {step}: the dynamics service would publish no command: {field} is not finite")]
    NonFinite {
        /// Step.
        step: u64,
        /// What was not finite.
        field: &'static str,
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

/// [`run_to`], also handing every recorded line to `observe` (in step order).
pub fn run_with(
    opts: &RunOptions,
    mut out: Option<&mut dyn Write>,
    mut observe: Option<&mut dyn FnMut(&Line)>,
) -> Result<FusedOutput, FusedError> {
    use wmra_bus::ServiceParams as _;
    let started = std::time::Instant::now();
    let model = &opts.model;
    let plant_model = if opts.goal_options.ignore_limits {
        model.without_limits()
    } else {
        model.clone()
    };
    let mut plant = opts.plant.clone();
    plant.start = wmra_plant::StartParam::OnGoal;
    plant.stop_at_rest = true;
    plant
        .validate(&plant_model)
        .map_err(|e| FusedError::Invalid(e.to_string()))?;
    opts.planner
        .validate(model)
        .map_err(|e| FusedError::Invalid(e.to_string()))?;
    opts.dynamics
        .validate(model)
        .map_err(|e| FusedError::Invalid(e.to_string()))?;
    let goal = run_goal(opts);
    // The plant's check of the goal's fields (it would refuse it, and the run never start).
    wmra_proto::valid::goal(&goal).map_err(|e| FusedError::Invalid(e.to_string()))?;
    let dt = plant.dt;
    let gains = opts.dynamics.gains();
    let dof = model.dof();
    let mut state = plant.initial_state(&plant_model);

    // Step 0 admits the goal: the planner answers from state 0, the dynamics service decodes
    // the trajectory from its wire form.
    let start = wmra_planner::Start {
        t: 0.0,
        q: state.q,
        qd: state.qd,
    };
    let planned = wmra_planner::plan(model, &opts.planner, &goal, &start);
    // The rejection as the torque stream carries it: (code, reason).
    let (trajectory, rejection): (Option<Trajectory>, Option<(String, String)>) = match planned {
        Ok(p) => {
            let wire = trajectory_to_proto(&p.trajectory, &p.target_q, dof);
            match trajectory_from_proto(&wire, dof) {
                Ok(tr) => (Some(tr), None),
                Err(e) => (
                    None,
                    Some((
                        "plan_refused".to_string(),
                        format!(
                            "the PlanResult from planner \"default\" for goal 1 (step 0) was refused: {e}"
                        ),
                    )),
                ),
            }
        }
        Err(r) => (None, Some((r.code.to_string(), r.reason))),
    };
    let end = trajectory.as_ref().map(Trajectory::end_time);

    let mut line = Vec::with_capacity(256);
    let effort = plant_model.effort_limits();
    let bound: [f64; 5] = std::array::from_fn(|i| plant.torque_bound_factor * effort[i]);
    let mut written = 0u64;
    let mut k = 0u64;
    let (success, reason) = loop {
        let t = k as f64 * dt;
        // The dynamics service's command for state k.
        let reference = match &trajectory {
            Some(tr) => Reference::from(tr.sample(t)),
            None => Reference::hold(state.q),
        };
        let torque = command(model, &gains, &state, &reference)
            .map_err(|field| FusedError::NonFinite { step: k, field })?;
        // The plant's verdict: an absurd command gets the safe hold.
        let applied = if (0..dof).all(|i| torque[i].abs() <= bound[i]) {
            torque
        } else {
            wmra_plant::clock::hold_torque(&plant_model, plant.hold_deceleration, &state)
        };
        if out.is_some() || observe.is_some() {
            let l = Line {
                step: k,
                t,
                q: Joints::new(&state.q, dof),
                qd: Joints::new(&state.qd, dof),
                tau: Joints::new(&torque, dof),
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
        // The end-of-run test on the torque stream's goal status.
        if let Some((code, reason)) = &rejection {
            break (false, format!("goal 1 was rejected: {reason} ({code})"));
        }
        let done = end.is_some_and(|e| t + 1e-12 >= e);
        if done {
            let v = wmra_plant::clock::at_rest(&plant, &plant_model, &state, 1, opts.goal, k, t);
            if let Some(verdict) = v {
                break verdict;
            }
        }
        if k >= plant.max_steps {
            break (false, format!("max_steps = {} reached", plant.max_steps));
        }
        state = wmra_plant::step_once(&plant_model, &plant, &state, &applied).map_err(|e| {
            FusedError::Integration {
                step: k,
                message: e.to_string(),
            }
        })?;
        k += 1;
    };
    if let Some(w) = out.as_mut() {
        w.flush()?;
    }
    let tool = model.tool_position(&state.q);
    let tool_error = (tool - Vector3::from(opts.goal)).norm();
    let report = RunReport {
        outcome: wmra_plant::Outcome {
            last_step: k,
            t: k as f64 * dt,
            success,
            reason: reason.clone(),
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
    Ok(FusedOutput {
        report,
        motion_end: end,
    })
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

/// The dynamics service's command (`computed_torque`), or the field that is not finite.
fn command(
    model: &Chain,
    gains: &Gains,
    s: &ChainState,
    reference: &Reference,
) -> Result<Vector5<f64>, &'static str> {
    let t = computed_torque(model, gains, &s.q, &s.qd, reference);
    if let Some((field, _, _)) = t.first_non_finite() {
        return Err(field);
    }
    if reference
        .q
        .iter()
        .chain(reference.qd.iter())
        .any(|x| !x.is_finite())
    {
        return Err("the reference");
    }
    Ok(t.tau)
}
