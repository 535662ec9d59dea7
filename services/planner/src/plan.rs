//! Planning one admitted goal: a pure function of the model, the planner's parameters, the
//! goal and the state at its admission step.
//!
//! 1. **IK at every point.** The goal's via points in order, then its target, each solved with
//!    [`wmra_model::ik::solve`]: `options.ignore_limits` turns the limits off; the track policy
//!    is `NEAREST` → [`TrackPolicy::Nearest`] from the previous point's `y_b` (the state's for
//!    the first point), `FIXED` → [`TrackPolicy::Fixed`]`(options.track_position)` (required),
//!    `MANIPULABILITY` → [`TrackPolicy::Manipulability`]. With the limits off, each angle is
//!    taken modulo 2 pi nearest to the previous point's (the tool position is the same), so
//!    that the path never winds round the long way.
//! 2. **Timing.** With `goal.duration` the whole path takes exactly that long (split over the
//!    segments in proportion to their shortest durations). Without it every segment takes
//!    `params.duration_safety` times the shortest duration within the model's velocity limits
//!    ([`min_duration`], exact for a single segment), at least `params.min_duration`; a
//!    multi-segment path is then stretched until its sampled peak speed is within
//!    `limit / duration_safety`. A goal that fixes a duration too short for the limits is
//!    accepted with a `speed_limit` warning (the plant decides what is physical).
//! 3. **Path.** One segment: from rest (`qd == 0` exactly) `PATH_KIND_CUBIC` is the paper's
//!    cubic (eq. 23-26, [`Trajectory::cubic`]); from a moving state it is
//!    [`Trajectory::cubic_with_velocity`] to rest, so a preempting goal starts at the velocity
//!    the arm has (velocity-continuous); `PATH_KIND_QUINTIC` is [`Trajectory::quintic`] from
//!    the state's velocity with start acceleration 0 (the arm's acceleration is not in the
//!    state, so a preempted quintic is continuous in velocity, not in acceleration) to rest
//!    with zero acceleration. Several segments: [`Trajectory::via_points`] (C2 cubic spline or
//!    quintic pieces); from a moving state its first segment is replaced by the Hermite piece
//!    from the state's `(q, qd)` (acceleration 0 for quintic) to the spline's position and
//!    velocity at the first via point (and its acceleration, for quintic).
//! 4. **Checks.** A path that leaves the position limits (limits on) or exceeds a velocity
//!    limit is accepted with a warning; an IK failure is a [`Rejection`] whose reason is the
//!    IK error's text, prefixed by the point (`Goal.target` or `Goal.via[i]`).

use std::f64::consts::TAU;

use wmra_model::ik::{self, IkError, IkOptions, TrackPolicy};
use wmra_model::trajectory::{min_duration, Trajectory, TrajectoryError, ViaKind};
use wmra_model::{Model, Vector3, Vector4, JOINT_NAMES, NDOF, Y_B};
use wmra_proto::check;
use wmra_proto::v1;

use crate::timing::{peak_effort_ratio, scale_to_effort};
use crate::{Params, Timing};

/// Rejection codes, as carried in `PlanResult.rejected.code` and the Error Event.
pub mod codes {
    /// The target or a via point is outside the reachable annulus.
    pub const OUT_OF_REACH: &str = "out_of_reach";
    /// Reachable, but not with every joint within its limits.
    pub const JOINT_LIMIT: &str = "joint_limit";
    /// Torque timing: no duration keeps the inverse dynamics within the effort bounds.
    pub const EFFORT_LIMIT: &str = "effort_limit";
    /// Reachable from some track position, but from none within the joint limits.
    pub const NO_TRACK_POSITION: &str = "no_track_position";
    /// A fixed track position is outside the track.
    pub const TRACK: &str = "track";
    /// The goal's fields are invalid (including `TRACK_POLICY_FIXED` without a position).
    pub const INVALID_GOAL: &str = "invalid_goal";
}

/// Warning codes of an accepted plan.
pub mod warnings {
    /// The path's peak speed exceeds a velocity limit (the goal fixed the duration).
    pub const SPEED_LIMIT: &str = "speed_limit";
    /// The path leaves a position limit (a preempted motion overshooting, a spline).
    pub const PATH_OUTSIDE_LIMITS: &str = "path_outside_limits";
    /// The arm already moves faster than a velocity limit at the admission step.
    pub const INITIAL_SPEED: &str = "initial_speed";
    /// No solution keeps the planner's margin from the limits: planned within the limits.
    pub const LIMIT_MARGIN: &str = "limit_margin";
}

/// Samples per segment of the peak-speed and position checks (plus both ends).
pub const CHECK_SAMPLES: usize = 128;

/// Relative slack of the speed and position checks.
const CHECK_SLACK: f64 = 1e-9;

/// Where a plan starts: the admission step's time, position and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// Sim time of the admission step, s.
    pub t: f64,
    /// Joint position `[theta1, theta2, theta3, y_b]` (rad, m).
    pub q: Vector4<f64>,
    /// Joint velocity (rad/s, m/s).
    pub qd: Vector4<f64>,
}

impl Start {
    /// A start at rest.
    pub fn at_rest(t: f64, q: Vector4<f64>) -> Self {
        Self {
            t,
            q,
            qd: Vector4::zeros(),
        }
    }

    /// The start given by a received Admission (validated by `wmra_proto::valid::admission`).
    pub fn from_admission(a: &wmra_proto::valid::AdmissionView) -> Self {
        Self {
            t: a.t,
            q: a.q,
            qd: a.qd,
        }
    }
}

/// Why a goal was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{code}: {reason}")]
pub struct Rejection {
    /// One of [`codes`].
    pub code: &'static str,
    /// Human-readable reason naming the field or joint, its value and the bound.
    pub reason: String,
}

impl Rejection {
    fn new(code: &'static str, reason: impl Into<String>) -> Self {
        Self {
            code,
            reason: reason.into(),
        }
    }

    fn invalid(e: impl std::fmt::Display) -> Self {
        Self::new(codes::INVALID_GOAL, e.to_string())
    }

    /// The rejection for an IK failure at `point` (e.g. `Goal.target`).
    pub fn from_ik(point: &str, e: &IkError) -> Self {
        Self::new(ik_code(e), format!("{point}: {e}"))
    }

    /// The wire form.
    pub fn to_proto(&self) -> v1::Rejection {
        v1::Rejection {
            code: self.code.to_string(),
            reason: self.reason.clone(),
        }
    }
}

/// The rejection code of an IK error.
pub fn ik_code(e: &IkError) -> &'static str {
    match e {
        IkError::NonFinite { .. } => codes::INVALID_GOAL,
        IkError::OutOfReach { .. } => codes::OUT_OF_REACH,
        IkError::JointLimit { .. } => codes::JOINT_LIMIT,
        IkError::Track { .. } => codes::TRACK,
        IkError::NoTrackPosition { .. } => codes::NO_TRACK_POSITION,
    }
}

/// Something worth an Event about an accepted plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    /// One of [`warnings`].
    pub code: &'static str,
    /// Naming the joint, the value and the bound.
    pub message: String,
}

/// An accepted plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The joint trajectory, starting at the admission step's time.
    pub trajectory: Trajectory,
    /// The joint target at its end.
    pub target_q: Vector4<f64>,
    /// Accepted with these remarks.
    pub warnings: Vec<Warning>,
    /// How the duration was chosen: `goal`, `velocity_limits` or `torque_limits`.
    pub timing: &'static str,
    /// Peak |inverse-dynamics effort| / effort limit along the path, per coordinate.
    pub peak_effort_ratio: [f64; NDOF],
}

/// Plan `goal` from `start` (see the module docs).
pub fn plan(
    model: &Model,
    params: &Params,
    goal: &v1::Goal,
    start: &Start,
) -> Result<Plan, Rejection> {
    let target = check::goal(goal).map_err(Rejection::invalid)?;
    for (name, v) in [("q", &start.q), ("qd", &start.qd)] {
        check::joints(&format!("JointState.{name}"), v.as_slice()).map_err(Rejection::invalid)?;
    }
    check::finite("JointState.t", start.t).map_err(Rejection::invalid)?;
    let opts = goal.options.unwrap_or_default();
    let limits = !opts.ignore_limits;
    let policy = match v1::TrackPolicy::try_from(opts.track_policy) {
        Ok(v1::TrackPolicy::Nearest) => Policy::Nearest,
        Ok(v1::TrackPolicy::Fixed) => match opts.track_position {
            Some(y) => Policy::Fixed(y),
            None => {
                return Err(Rejection::new(
                    codes::INVALID_GOAL,
                    "Goal.options.track_position is missing: TRACK_POLICY_FIXED requires it \
                     (y_b in m)",
                ))
            }
        },
        Ok(v1::TrackPolicy::Manipulability) => Policy::Manipulability,
        Err(_) => {
            return Err(Rejection::invalid(format!(
                "Goal.options.track_policy: is {}, must be 0, 1 or 2",
                opts.track_policy
            )))
        }
    };
    let kind = match v1::PathKind::try_from(opts.path) {
        Ok(v1::PathKind::Cubic) => ViaKind::Cubic,
        Ok(v1::PathKind::Quintic) => ViaKind::Quintic,
        Err(_) => {
            return Err(Rejection::invalid(format!(
                "Goal.options.path: is {}, must be 0 or 1",
                opts.path
            )))
        }
    };

    // 1. IK at every point, in order: first with the limits shrunk by the margins (the arm
    // then never rides an end stop at a target), else within the limits themselves.
    let mut warns = Vec::new();
    let margin_model = if limits {
        model.with_position_margin(&params.margins())
    } else {
        None
    };
    let mut points = Vec::with_capacity(goal.via.len() + 2);
    points.push(start.q);
    let targets = goal
        .via
        .iter()
        .enumerate()
        .map(|(i, v)| (format!("Goal.via[{i}]"), Vector3::new(v.x, v.y, v.z)))
        .chain(std::iter::once((
            "Goal.target".to_string(),
            Vector3::from(target),
        )));
    for (name, p) in targets {
        let prev = points.last().copied().unwrap_or(start.q);
        let track = match policy {
            Policy::Nearest => TrackPolicy::Nearest(prev[Y_B]),
            Policy::Fixed(y) => TrackPolicy::Fixed(y),
            Policy::Manipulability => TrackPolicy::Manipulability,
        };
        let opts = IkOptions { limits, track };
        let kept = margin_model
            .as_ref()
            .and_then(|m| ik::solve(m, &p, &opts).ok());
        let mut q = match kept {
            Some(q) => q,
            None => {
                let q = ik::solve(model, &p, &opts).map_err(|e| Rejection::from_ik(&name, &e))?;
                if margin_model.is_some() {
                    warns.push(Warning {
                        code: warnings::LIMIT_MARGIN,
                        message: format!(
                            "{name}: no solution keeps joint_margin = {} rad / track_margin = {} m from the limits; planned within the limits themselves",
                            params.joint_margin, params.track_margin
                        ),
                    });
                }
                q
            }
        };
        if !limits {
            for i in 0..Y_B {
                q[i] = nearest_turn(q[i], prev[i]);
            }
        }
        points.push(q);
    }
    let target_q = points.last().copied().unwrap_or(start.q);

    // 2. Timing.
    let vmax = model.limits().velocity;
    let v0_timing = timing_velocity(&start.qd, &vmax, &mut warns);
    let tmin: Vec<f64> = points
        .windows(2)
        .enumerate()
        .map(|(k, w)| {
            let v = if k == 0 { v0_timing } else { Vector4::zeros() };
            min_duration(&w[0], &w[1], &v, &vmax, kind)
        })
        .collect::<Result<_, _>>()
        .map_err(Rejection::invalid)?;
    let fixed = goal.duration;
    let torque = fixed.is_none() && params.timing == Timing::Torque;
    let bounds = params.effort_bounds(model);
    let (mut durations, timing) = match fixed {
        Some(total) => (split(total, &tmin), "goal"),
        None if torque => {
            // The shortest durations within the velocity limits, then stretched (one common
            // factor) until the effort bounds hold; at least min_duration in all.
            let total: f64 = tmin.iter().sum();
            let floor = if total > 0.0 {
                (params.min_duration / total).max(1.0)
            } else {
                1.0
            };
            let base: Vec<f64> = tmin
                .iter()
                .map(|t| {
                    if total > 0.0 {
                        t * floor
                    } else {
                        params.min_duration / tmin.len() as f64
                    }
                })
                .collect();
            let (_, tr) = scale_to_effort(model, &base, &bounds, &vmax, |d| {
                build(start, &points, d, kind).ok()
            })
            .map_err(|e| {
                Rejection::new(
                    codes::EFFORT_LIMIT,
                    format!(
                        "{} needs {:.3} x its effort bound {:.6} {} even over {:.3} s: no duration keeps the inverse dynamics within effort_fraction = {} of the effort limits",
                        JOINT_NAMES[e.joint],
                        e.ratio,
                        bounds[e.joint],
                        effort_unit(e.joint),
                        e.duration,
                        params.effort_fraction
                    ),
                )
            })?;
            (
                tr.segments.iter().map(|s| s.duration).collect(),
                "torque_limits",
            )
        }
        None => (
            tmin.iter()
                .map(|t| (params.duration_safety * t).max(params.min_duration))
                .collect(),
            "velocity_limits",
        ),
    };

    // 3. Path.
    let mut trajectory = build(start, &points, &durations, kind).map_err(Rejection::invalid)?;
    if fixed.is_none() && !torque && points.len() > 2 {
        // Via velocities make the spline faster than its single-segment estimates: stretch.
        for _ in 0..8 {
            let peak = peak_speed(&trajectory);
            let ratio = (0..NDOF)
                .map(|j| peak[j] * params.duration_safety / vmax[j])
                .fold(1.0_f64, f64::max);
            if ratio <= 1.0 + CHECK_SLACK {
                break;
            }
            for d in &mut durations {
                *d *= ratio * (1.0 + 1e-6);
            }
            trajectory = build(start, &points, &durations, kind).map_err(Rejection::invalid)?;
        }
    }

    // 4. Checks.
    let peak = peak_speed(&trajectory);
    for j in 0..NDOF {
        if peak[j] > vmax[j] * (1.0 + CHECK_SLACK) {
            let why = match fixed {
                Some(d) => format!("the goal fixed the duration at {d} s"),
                None => "the arm was already faster at the admission step".to_string(),
            };
            warns.push(Warning {
                code: warnings::SPEED_LIMIT,
                message: format!(
                    "{} peaks at {:.6} {}, above its velocity limit {:.6} ({why})",
                    JOINT_NAMES[j],
                    peak[j],
                    speed_unit(j),
                    vmax[j]
                ),
            });
        }
    }
    if limits {
        let (lo, hi) = excursion(&trajectory);
        for j in 0..NDOF {
            let r = model.limits().position[j];
            let slack = CHECK_SLACK * r.span().max(1.0);
            if lo[j] < r.min - slack || hi[j] > r.max + slack {
                warns.push(Warning {
                    code: warnings::PATH_OUTSIDE_LIMITS,
                    message: format!(
                        "{} spans [{:.6}, {:.6}] {} along the path, outside its limits \
                         [{:.6}, {:.6}]",
                        JOINT_NAMES[j],
                        lo[j],
                        hi[j],
                        position_unit(j),
                        r.min,
                        r.max
                    ),
                });
            }
        }
    }
    let peak_effort_ratio = peak_effort_ratio(model, &trajectory, &model.limits().effort);
    Ok(Plan {
        trajectory,
        target_q,
        warnings: warns,
        timing,
        peak_effort_ratio,
    })
}

#[derive(Debug, Clone, Copy)]
enum Policy {
    Nearest,
    Fixed(f64),
    Manipulability,
}

/// `a + 2 k pi` nearest to `reference`.
fn nearest_turn(a: f64, reference: f64) -> f64 {
    a - TAU * ((a - reference) / TAU).round()
}

/// The start velocity used for timing: clamped into the velocity limits (with a warning),
/// since no duration can bring an initial speed above its limit back within it.
fn timing_velocity(
    qd: &Vector4<f64>,
    vmax: &[f64; NDOF],
    warns: &mut Vec<Warning>,
) -> Vector4<f64> {
    let mut v = *qd;
    for j in 0..NDOF {
        if v[j].abs() > vmax[j] {
            warns.push(Warning {
                code: warnings::INITIAL_SPEED,
                message: format!(
                    "{} moves at {:.6} {} at the admission step, above its velocity limit {:.6}",
                    JOINT_NAMES[j],
                    v[j],
                    speed_unit(j),
                    vmax[j]
                ),
            });
            v[j] = v[j].clamp(-vmax[j], vmax[j]);
        }
    }
    v
}

/// Split `total` over segments in proportion to their shortest durations (a segment that
/// needs no time gets a small share, all equal when nothing moves).
fn split(total: f64, tmin: &[f64]) -> Vec<f64> {
    let top = tmin.iter().copied().fold(0.0_f64, f64::max);
    if top <= 0.0 {
        return vec![total / tmin.len() as f64; tmin.len()];
    }
    let weights: Vec<f64> = tmin.iter().map(|t| t.max(1e-3 * top)).collect();
    let sum: f64 = weights.iter().sum();
    weights.iter().map(|w| total * w / sum).collect()
}

/// The path through `points` (the first is the start) with the given segment durations.
fn build(
    start: &Start,
    points: &[Vector4<f64>],
    durations: &[f64],
    kind: ViaKind,
) -> Result<Trajectory, TrajectoryError> {
    let (t0, q0, v0) = (start.t, start.q, start.qd);
    let zero = Vector4::zeros();
    let moving = v0 != zero;
    if points.len() == 2 {
        let (qf, tf) = (points[1], durations[0]);
        return match kind {
            ViaKind::Cubic if !moving => Trajectory::cubic(t0, q0, qf, tf),
            ViaKind::Cubic => Trajectory::cubic_with_velocity(t0, q0, v0, qf, zero, tf),
            ViaKind::Quintic => Trajectory::quintic(t0, q0, v0, zero, qf, zero, zero, tf),
        };
    }
    let mut tr = Trajectory::via_points(t0, points, durations, kind)?;
    if moving {
        let via = tr.segments[1].sample_local(0.0);
        let first = match kind {
            ViaKind::Cubic => {
                Trajectory::cubic_with_velocity(t0, q0, v0, points[1], via.qd, durations[0])?
            }
            ViaKind::Quintic => {
                Trajectory::quintic(t0, q0, v0, zero, points[1], via.qd, via.qdd, durations[0])?
            }
        };
        tr.segments[0] = first.segments[0];
    }
    Ok(tr)
}

/// Local times at which a segment of length `d` is checked.
fn check_times(d: f64) -> impl Iterator<Item = f64> {
    (0..=CHECK_SAMPLES).map(move |i| d * i as f64 / CHECK_SAMPLES as f64)
}

/// Sampled peak speed of every coordinate.
pub fn peak_speed(tr: &Trajectory) -> [f64; NDOF] {
    let mut peak = [0.0_f64; NDOF];
    for seg in &tr.segments {
        for tau in check_times(seg.duration) {
            let s = seg.sample_local(tau);
            for (p, v) in peak.iter_mut().zip(s.qd.iter()) {
                *p = p.max(v.abs());
            }
        }
    }
    peak
}

/// Sampled lowest and highest position of every coordinate.
fn excursion(tr: &Trajectory) -> ([f64; NDOF], [f64; NDOF]) {
    let mut lo = [f64::INFINITY; NDOF];
    let mut hi = [f64::NEG_INFINITY; NDOF];
    for seg in &tr.segments {
        for tau in check_times(seg.duration) {
            let s = seg.sample_local(tau);
            for j in 0..NDOF {
                lo[j] = lo[j].min(s.q[j]);
                hi[j] = hi[j].max(s.q[j]);
            }
        }
    }
    (lo, hi)
}

fn effort_unit(j: usize) -> &'static str {
    if j == Y_B {
        "N"
    } else {
        "N·m"
    }
}

fn speed_unit(j: usize) -> &'static str {
    if j == Y_B {
        "m/s"
    } else {
        "rad/s"
    }
}

fn position_unit(j: usize) -> &'static str {
    if j == Y_B {
        "m"
    } else {
        "rad"
    }
}
