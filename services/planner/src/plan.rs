//! Planning one admitted goal: a pure function of the model's chain, the planner's parameters,
//! the goal and the state at its admission step. Joint vectors are `Vector5` in `q` order
//! `[theta1, theta2, theta3, s, z_b]` (`s = y_b` on the straight track); `dof =
//! chain.dof()` of them are used (4, or 5 with the rail; slot 4 is 0 at 4 DOF).
//!
//! 1. **IK at every point.** The goal's via points in order, then its target, each solved with
//!    [`wmra_model::chain::ik::solve`]: `options.ignore_limits` turns the limits off; the
//!    track policy is `NEAREST` → [`ChainPolicy::Nearest`] from the previous point's `(s, z_b)`
//!    (the state's for the first point), `FIXED` → [`ChainPolicy::Fixed`] at
//!    `options.track_position` (required) and `options.rail_position` (the state's `z_b`
//!    when absent), `MANIPULABILITY` → [`ChainPolicy::Manipulability`]. On the straight
//!    track these are the 4-DOF `ik::TrackPolicy` values exactly. A `rail_position` on a model
//!    without the rail is an invalid goal. Each target is first solved on the chain with its
//!    ranges shrunk by the margins ([`crate::margin`]), else on the chain itself (with a
//!    `limit_margin` warning). With the limits off, each angle is taken modulo 2 pi nearest to
//!    the previous point's (the tool position is the same), so that the path never winds round
//!    the long way.
//! 2. **Timing.** With `goal.duration` the whole path takes exactly that long (split over the
//!    segments in proportion to their shortest durations). Without it every segment takes
//!    `params.duration_safety` times the shortest duration within the chain's velocity limits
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

use wmra_model::chain::ik::{self, ChainIkError, ChainPolicy};
use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::ik::IkError;
use wmra_model::trajectory::{min_duration, Trajectory, TrajectoryError, ViaKind};
use wmra_model::{Vector3, Vector5};
use wmra_proto::check;
use wmra_proto::v1;

use crate::sample::excursion;
pub use crate::sample::{peak_speed, CHECK_SAMPLES};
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
    /// A fixed rail position (`Goal.options.rail_position`) is outside the rail (5 DOF).
    pub const RAIL: &str = "rail";
    /// Reachable from some base position, but from no `(s, z_b)` on the track and the rail
    /// within the joint limits (5 DOF).
    pub const NO_BASE_POSITION: &str = "no_base_position";
    /// The goal's fields are invalid (including `TRACK_POLICY_FIXED` without a position, and
    /// a `rail_position` on a model without the rail).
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

/// Relative slack of the speed and position checks.
const CHECK_SLACK: f64 = 1e-9;

/// Where a plan starts: the admission step's time, position and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// Sim time of the admission step, s.
    pub t: f64,
    /// Joint position `[theta1, theta2, theta3, s, z_b]` (rad, m; `s = y_b` on the
    /// straight track; slot 4 is 0 at 4 DOF).
    pub q: Vector5<f64>,
    /// Joint velocity (rad/s, m/s).
    pub qd: Vector5<f64>,
}

impl Start {
    /// A start at rest.
    pub fn at_rest(t: f64, q: Vector5<f64>) -> Self {
        Self {
            t,
            q,
            qd: Vector5::zeros(),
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
    pub fn from_ik(point: &str, e: &ChainIkError) -> Self {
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
pub fn ik_code(e: &ChainIkError) -> &'static str {
    match e {
        ChainIkError::Ik(e) => match e {
            IkError::NonFinite { .. } => codes::INVALID_GOAL,
            IkError::OutOfReach { .. } => codes::OUT_OF_REACH,
            IkError::JointLimit { .. } => codes::JOINT_LIMIT,
            IkError::Track { .. } => codes::TRACK,
            IkError::NoTrackPosition { .. } => codes::NO_TRACK_POSITION,
        },
        ChainIkError::Rail { .. } => codes::RAIL,
        ChainIkError::NoBasePosition { .. } => codes::NO_BASE_POSITION,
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
    /// The joint target at its end (slot 4 is 0 at 4 DOF).
    pub target_q: Vector5<f64>,
    /// Accepted with these remarks.
    pub warnings: Vec<Warning>,
    /// How the duration was chosen: `goal`, `velocity_limits` or `torque_limits`.
    pub timing: &'static str,
    /// Peak |inverse-dynamics effort| / effort limit along the path, per coordinate (`dof`
    /// entries).
    pub peak_effort_ratio: Vec<f64>,
}

/// Plan `goal` from `start` on `chain` (see the module docs).
pub fn plan(
    chain: &Chain,
    params: &Params,
    goal: &v1::Goal,
    start: &Start,
) -> Result<Plan, Rejection> {
    let dof = chain.dof();
    let names = chain.joint_names();
    let target = check::goal(goal).map_err(Rejection::invalid)?;
    for (name, v) in [("q", &start.q), ("qd", &start.qd)] {
        let field = format!("JointState.{name}");
        check::joints(&field, &v.as_slice()[..dof], dof).map_err(Rejection::invalid)?;
        if chain.rail().is_none() && v[Z_B] != 0.0 {
            return Err(Rejection::invalid(check::FieldError::new(
                format!("{field}[{Z_B}]"),
                format!(
                    "is {}, must be 0: the model has no rail ({dof} DOF {})",
                    v[Z_B],
                    check::joint_list(dof)
                ),
            )));
        }
    }
    check::finite("JointState.t", start.t).map_err(Rejection::invalid)?;
    let opts = goal.options.unwrap_or_default();
    let limits = !opts.ignore_limits;
    if let (None, Some(z)) = (chain.rail(), opts.rail_position) {
        return Err(Rejection::new(
            codes::INVALID_GOAL,
            format!(
                "Goal.options.rail_position: is {z} m, but the model has no rail ({dof} DOF \
                 [{}]): only a 5-DOF model takes a z_b",
                names.join(", ")
            ),
        ));
    }
    let policy = match v1::TrackPolicy::try_from(opts.track_policy) {
        Ok(v1::TrackPolicy::Nearest) => Policy::Nearest,
        Ok(v1::TrackPolicy::Fixed) => match (opts.track_position, opts.rail_position) {
            (Some(y), z) => Policy::Fixed(y, z.unwrap_or(start.q[Z_B])),
            // With the rail, a fixed rail position alone keeps the carriage where it is.
            (None, Some(z)) if chain.rail().is_some() => Policy::Fixed(start.q[S], z),
            (None, _) => {
                return Err(Rejection::new(
                    codes::INVALID_GOAL,
                    format!(
                        "Goal.options.track_position is missing: TRACK_POLICY_FIXED requires it \
                         ({} in m{})",
                        names[S],
                        if chain.rail().is_some() {
                            "; or give rail_position alone to keep s where it is"
                        } else {
                            ""
                        }
                    ),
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
    let margin_chain = if limits {
        chain.with_position_margin(&params.margins())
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
        let base = match policy {
            Policy::Nearest => ChainPolicy::Nearest {
                s: prev[S],
                z_b: prev[Z_B],
            },
            Policy::Fixed(s, z_b) => ChainPolicy::Fixed { s, z_b },
            Policy::Manipulability => ChainPolicy::Manipulability,
        };
        let kept = margin_chain
            .as_ref()
            .and_then(|m| ik::solve(m, &p, &base, limits).ok());
        let mut q = match kept {
            Some(q) => q,
            None => {
                let q = ik::solve(chain, &p, &base, limits)
                    .map_err(|e| Rejection::from_ik(&name, &e))?;
                if margin_chain.is_some() {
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
            for i in 0..S {
                q[i] = nearest_turn(q[i], prev[i]);
            }
        }
        points.push(q);
    }
    let target_q = points.last().copied().unwrap_or(start.q);

    // 2. Timing.
    let vlim = chain.velocity_limits();
    let vmax = &vlim[..dof];
    let v0_timing = timing_velocity(&start.qd, vmax, names, &mut warns);
    let tmin: Vec<f64> = points
        .windows(2)
        .enumerate()
        .map(|(k, w)| {
            let v = if k == 0 { v0_timing } else { Vector5::zeros() };
            min_duration(&w[0], &w[1], &v, vmax, kind)
        })
        .collect::<Result<_, _>>()
        .map_err(Rejection::invalid)?;
    let fixed = goal.duration;
    let torque = fixed.is_none() && params.timing == Timing::Torque;
    let bounds = params.effort_bounds(chain);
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
            let (_, tr) = scale_to_effort(chain, &base, &bounds[..dof], vmax, |d| {
                build(start, &points, d, kind).ok()
            })
            .map_err(|e| {
                Rejection::new(
                    codes::EFFORT_LIMIT,
                    format!(
                        "{} needs {:.3} x its effort bound {:.6} {} even over {:.3} s: no duration keeps the inverse dynamics within effort_fraction = {} of the effort limits",
                        names[e.joint],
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
            let ratio = (0..dof)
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
    for j in 0..dof {
        if peak[j] > vmax[j] * (1.0 + CHECK_SLACK) {
            let why = match fixed {
                Some(d) => format!("the goal fixed the duration at {d} s"),
                None => "the arm was already faster at the admission step".to_string(),
            };
            warns.push(Warning {
                code: warnings::SPEED_LIMIT,
                message: format!(
                    "{} peaks at {:.6} {}, above its velocity limit {:.6} ({why})",
                    names[j],
                    peak[j],
                    speed_unit(j),
                    vmax[j]
                ),
            });
        }
    }
    if limits {
        let (lo, hi) = excursion(&trajectory, dof);
        let position = chain.position_limits();
        for j in 0..dof {
            let r = position[j];
            let slack = CHECK_SLACK * r.span().max(1.0);
            if lo[j] < r.min - slack || hi[j] > r.max + slack {
                warns.push(Warning {
                    code: warnings::PATH_OUTSIDE_LIMITS,
                    message: format!(
                        "{} spans [{:.6}, {:.6}] {} along the path, outside its limits \
                         [{:.6}, {:.6}]",
                        names[j],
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
    let peak_effort_ratio = peak_effort_ratio(chain, &trajectory, &chain.effort_limits());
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
    /// `(s, z_b)`.
    Fixed(f64, f64),
    Manipulability,
}

/// `a + 2 k pi` nearest to `reference`.
fn nearest_turn(a: f64, reference: f64) -> f64 {
    a - TAU * ((a - reference) / TAU).round()
}

/// The start velocity used for timing: clamped into the velocity limits (with a warning),
/// since no duration can bring an initial speed above its limit back within it.
fn timing_velocity(
    qd: &Vector5<f64>,
    vmax: &[f64],
    names: &[&str],
    warns: &mut Vec<Warning>,
) -> Vector5<f64> {
    let mut v = *qd;
    for j in 0..vmax.len() {
        if v[j].abs() > vmax[j] {
            warns.push(Warning {
                code: warnings::INITIAL_SPEED,
                message: format!(
                    "{} moves at {:.6} {} at the admission step, above its velocity limit {:.6}",
                    names[j],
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
    points: &[Vector5<f64>],
    durations: &[f64],
    kind: ViaKind,
) -> Result<Trajectory, TrajectoryError> {
    let (t0, q0, v0) = (start.t, start.q, start.qd);
    let zero = Vector5::zeros();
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

fn effort_unit(j: usize) -> &'static str {
    if j >= S {
        "N"
    } else {
        "N·m"
    }
}

fn speed_unit(j: usize) -> &'static str {
    if j >= S {
        "m/s"
    } else {
        "rad/s"
    }
}

fn position_unit(j: usize) -> &'static str {
    if j >= S {
        "m"
    } else {
        "rad"
    }
}
