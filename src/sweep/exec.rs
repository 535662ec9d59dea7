//! One run of a sweep: its [`RunOptions`] (what `wmra run` would build from the equivalent
//! flags), the fused run, and the row of `results.csv` measured on its record lines.

use std::io::Write;
use std::time::Instant;

use wmra_bridge::Line;
use wmra_model::{Model, RigidBody};
use wmra_proto::v1;

use super::spec::{PathName, PolicyName, RunSpec};
use wmra_sim::embedded::RunOptions;
use wmra_sim::fused::{self, FusedError};

/// The measurements of one run (a row of `results.csv` without its parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Run index.
    pub index: usize,
    /// The run reached its goal and came to rest.
    pub success: bool,
    /// Why it ended (the plant's reason, the planner's rejection, or why it could not run).
    pub reason: String,
    /// Integration steps (`last_step`; None: the run did not start).
    pub steps: Option<u64>,
    /// Distance from the final tool position to the goal, m.
    pub final_error: Option<f64>,
    /// From the end of the planned motion to the first step from which the arm stays at
    /// rest to the end of the run, s (None: no motion, or not at rest at the end).
    pub settle: Option<f64>,
    /// Largest |tau_i| recorded, per coordinate of the run's model (N·m, N·m, N·m, N(, N)).
    pub peak_tau: Option<Vec<f64>>,
    /// The same as a fraction of the model's effort limits.
    pub peak_fraction: Option<Vec<f64>>,
    /// Σ over integrated steps of Σ_i |tau_i · qd_i| · dt, J.
    pub energy: Option<f64>,
    /// Duration of the planned motion, s (None: no plan).
    pub motion: Option<f64>,
    /// Wall time of this run (options, planning, stepping, record), ms.
    pub wall_ms: f64,
}

impl Row {
    /// A run that did not run (or stopped with an error before its end).
    pub fn failed(index: usize, reason: String, wall_ms: f64) -> Self {
        Self {
            index,
            success: false,
            reason,
            steps: None,
            final_error: None,
            settle: None,
            peak_tau: None,
            peak_fraction: None,
            energy: None,
            motion: None,
            wall_ms,
        }
    }
}

/// The options `wmra run` builds from the run's equivalent flags (see the module docs of
/// `sweep` for the mapping), or why the combination is invalid.
pub fn options(spec: &RunSpec) -> Result<RunOptions, String> {
    let l = &spec.layer;
    let goal = l.goal.ok_or("goal is not set")?;
    let mut o = RunOptions::new(goal);
    o.duration = l.duration;
    o.via = l.via.clone().unwrap_or_default();
    let policy = match (l.track_policy, l.track_position.or(l.rail_position)) {
        (Some(PolicyName::Fixed), _) | (None, Some(_)) => v1::TrackPolicy::Fixed,
        (Some(PolicyName::Nearest), _) | (None, None) => v1::TrackPolicy::Nearest,
        (Some(PolicyName::Manipulability), _) => v1::TrackPolicy::Manipulability,
    };
    if policy == v1::TrackPolicy::Fixed && l.track_position.is_none() && l.rail_position.is_none() {
        return Err(
            "track_policy = \"fixed\" needs track_position (m) or rail_position (m)".into(),
        );
    }
    o.goal_options = v1::GoalOptions {
        ignore_limits: l.ignore_limits.unwrap_or(false),
        track_policy: policy as i32,
        // Only the fixed policy reads it (as `--track`, which implies `fixed`).
        track_position: if policy == v1::TrackPolicy::Fixed {
            l.track_position
        } else {
            None
        },
        path: match l.path {
            Some(PathName::Quintic) => v1::PathKind::Quintic,
            Some(PathName::Cubic) | None => v1::PathKind::Cubic,
        } as i32,
        rail_position: if policy == v1::TrackPolicy::Fixed {
            l.rail_position
        } else {
            None
        },
    };
    let base = spec.model.clone().unwrap_or_default();
    o.model = match l.payload {
        Some(m) => with_payload(base.model(), m)
            .and_then(|arm| base.with_model(&arm))
            .map_err(|e| format!("payload = {m}: {e}"))?,
        None => base,
    };
    if let Some(dt) = l.dt {
        o.plant.dt = dt;
    }
    if let Some(n) = l.substeps {
        o.plant.substeps = n;
    }
    if let Some(n) = l.max_steps {
        o.plant.max_steps = n;
    }
    if let Some(t) = l.timing {
        o.planner.timing = t;
    }
    if let Some(w) = l.natural_frequency {
        let g = wmra_dynamics::Gains::critically_damped(w);
        o.dynamics.set_gains(&g, o.model.dof());
    }
    if let Some(kp) = l.kp {
        o.dynamics.kp = Some(kp.to_vec());
    }
    if let Some(kd) = l.kd {
        o.dynamics.kd = Some(kd.to_vec());
    }
    Ok(o)
}

/// `model` with its payload replaced by a point mass of `kg` at the tool point (frame 4's
/// origin, `a3` along x3), which the model lumps into the forearm by the parallel-axis
/// theorem; 0 kg: no payload. The same as a model file's
/// `[bodies.payload] mass = kg, com = [0, 0, 0], inertia = [0, 0, 0, 0, 0, 0]`.
pub fn with_payload(model: &Model, kg: f64) -> Result<Model, wmra_model::ModelError> {
    let mut p = *model.params();
    p.bodies.payload = (kg > 0.0).then(|| RigidBody::point(kg, [0.0; 3]));
    Model::new(p)
}

/// Running measurements over the record lines.
struct Meter {
    dt: f64,
    rest: f64,
    peak: Vec<f64>,
    energy: f64,
    /// The last line's power, added once the step after it is integrated.
    pending: f64,
    lines: u64,
    /// The first step of the current stretch at rest (None: moving at the last line).
    rest_from: Option<f64>,
}

impl Meter {
    fn new(dt: f64, rest: f64, dof: usize) -> Self {
        Self {
            dt,
            rest,
            peak: vec![0.0; dof],
            energy: 0.0,
            pending: 0.0,
            lines: 0,
            rest_from: None,
        }
    }
    fn observe(&mut self, l: &Line) {
        self.energy += self.pending;
        let mut power = 0.0;
        let mut vmax: f64 = 0.0;
        for i in 0..self.peak.len().min(l.dof()) {
            self.peak[i] = self.peak[i].max(l.tau[i].abs());
            power += (l.tau[i] * l.qd[i]).abs();
            vmax = vmax.max(l.qd[i].abs());
        }
        self.pending = power * self.dt;
        if vmax <= self.rest {
            self.rest_from.get_or_insert(l.t);
        } else {
            self.rest_from = None;
        }
        self.lines += 1;
    }
}

/// Run `spec` fused, writing its record to `record` when given. A run that fails (rejected
/// goal, invalid combination, integration failure) is a row with `success = false`; only a
/// failing record write is an error.
pub fn run_one(spec: &RunSpec, record: Option<&mut dyn Write>) -> std::io::Result<Row> {
    let started = Instant::now();
    match options(spec) {
        Ok(o) => run_options(spec.index, &o, record, started),
        Err(why) => Ok(Row::failed(spec.index, why, ms(started))),
    }
}

fn ms(s: Instant) -> f64 {
    s.elapsed().as_secs_f64() * 1e3
}

/// Run the options of run `index` (from [`options`]) fused; the row's wall time counts from
/// `started`.
pub fn run_options(
    index: usize,
    opts: &RunOptions,
    record: Option<&mut dyn Write>,
    started: Instant,
) -> std::io::Result<Row> {
    let effort = opts.model.effort_limits();
    let mut meter = Meter::new(opts.plant.dt, opts.plant.rest_velocity, opts.model.dof());
    let mut observe = |l: &Line| meter.observe(l);
    let out = fused::run_with(opts, record, Some(&mut observe));
    let mut row = match out {
        Ok(out) => {
            let r = &out.report;
            let settle = match (out.motion_end, meter.rest_from) {
                (Some(end), Some(from)) => {
                    Some((from.max(first_at_or_after(end, opts.plant.dt)) - end).max(0.0))
                }
                _ => None,
            };
            Row {
                index,
                success: r.outcome.success,
                reason: r.outcome.reason.clone(),
                steps: Some(r.outcome.last_step),
                final_error: Some(r.tool_error),
                settle,
                peak_tau: None,
                peak_fraction: None,
                energy: None,
                motion: out.motion_end,
                wall_ms: 0.0,
            }
        }
        Err(FusedError::Io(e)) => return Err(e),
        Err(e) => Row::failed(index, e.to_string(), 0.0),
    };
    if meter.lines > 0 {
        row.peak_fraction = Some(meter.peak.iter().zip(effort).map(|(p, e)| p / e).collect());
        row.peak_tau = Some(meter.peak);
        row.energy = Some(meter.energy);
        if row.steps.is_none() {
            row.steps = Some(meter.lines - 1);
        }
    }
    row.wall_ms = ms(started);
    Ok(row)
}

/// Sim time of the first step at or after `t` (the plant's end-of-motion test, `k dt + 1e-12
/// >= t`).
fn first_at_or_after(t: f64, dt: f64) -> f64 {
    let mut k = (t / dt).floor().max(0.0);
    while k * dt + 1e-12 < t {
        k += 1.0;
    }
    k * dt
}
