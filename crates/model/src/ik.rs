//! Closed-form inverse kinematics (eq. 4-15 of the paper, derived again and corrected), its
//! four branches, joint-limit handling and the choice of the track position `y_b`.
//!
//! # Derivation
//!
//! Write `u = Y - y_b`, `w = Z - d1` and let `r` be the signed horizontal reach of the arm in
//! its own vertical plane. Rotating eq. 4-6 by `-theta1` gives
//!
//! ```text
//! X = c1 r,   u = s1 r,   r = a2 c2 + a3 c23,   w = a2 s2 + a3 s23.
//! ```
//!
//! So `r = +sqrt(X² + u²)` with `theta1 = atan2(u, X)` (eq. 15), **or** `r = -sqrt(X² + u²)`
//! with `theta1 + pi` (the shoulder reaching back over the turntable; the paper keeps only the
//! first). Squaring and adding, `r² + w² = a2² + a3² + 2 a2 a3 c3`, which is eq. 7; both signs
//! of `s3 = ±sqrt(1 - c3²)` solve it (eq. 8 keeps `+`). Expanding `c23` and `s23`,
//!
//! ```text
//! r = (a2 + a3 c3) c2 - a3 s3 s2
//! w = a3 s3 c2 + (a2 + a3 c3) s2
//! ```
//!
//! is linear in `(c2, s2)` with determinant `D = (a2 + a3 c3)² + (a3 s3)² = a2² + a3² + 2 a2 a3 c3`.
//! Cramer's rule gives
//!
//! ```text
//! c2 = ( r (a2 + a3 c3) + w a3 s3) / D        (eq. 12, correct)
//! s2 = ( w (a2 + a3 c3) - r a3 s3) / D        (eq. 13 has "+": wrong)
//! ```
//!
//! and `theta2 = atan2(s2, c2)`; `D > 0` cancels, so we use `atan2(D s2, D c2)` directly.
//! The test `paper_eq13_is_wrong` shows the paper's sign puts the tool elsewhere.
//!
//! # Branches and limits
//!
//! [`branches`] returns all four solutions at a given `y_b`: index `2 * shoulder + elbow` with
//! shoulder 0 = `theta1 = atan2(u, X)` (`r > 0`, the paper's), 1 = flipped (`theta1 + pi`,
//! `r < 0`); elbow 0 = `s3 >= 0` (the paper's eq. 8), 1 = `s3 <= 0`. Angles are normalised to
//! `(-pi, pi]`.
//!
//! Joint limits are checked modulo 2 pi: an angle satisfies `[min, max]` when some
//! `angle + 2 k pi` lies in it, and [`solve_at`] / [`solve`] return that representative, so a
//! returned solution always satisfies `m.limits().position[i].contains(q[i], 0.0)` exactly.
//! With Table 2's ranges the representative is the `(-pi, pi]` value. An angle that misses its
//! range by at most [`ANGLE_TOLERANCE`] (rounding in the closed form, e.g. a target computed
//! from a pose exactly at a limit) is snapped onto the bound; this moves the tool by less than
//! `ANGLE_TOLERANCE * (a2 + a3)`.
//!
//! # The track
//!
//! The track coordinate is redundant for a position target: [`TrackPolicy`] chooses it. The
//! set of feasible `y_b` (reachable, and every joint within limits) is a finite union of
//! intervals. [`feasible_track`] finds it exactly: every joint bound and both reach radii
//! are crossed only at `y_b` values known in closed form (e.g. `theta3 = b` where
//! `X² + u² + w² = a2² + a3² + 2 a2 a3 cos b`; `theta2 = b` where the target is on the circle of
//! radius `a3` around the elbow at `a2 (cos b, sin b)`; `theta1 = b` where `u cos b = X sin b`).
//! These breakpoints, plus 32 evenly spaced safety samples, cut the track into pieces of
//! constant feasibility; each piece is tested at its midpoint and each interval end is bisected
//! to [`TRACK_TOLERANCE`] on the feasible side, so every reported end is itself a verified
//! feasible position. Everything is deterministic and allocation-free except the `Vec` that
//! [`feasible_track`] returns.

use crate::kinematics::manipulability;
use crate::model::{Model, Range, JOINT_NAMES, THETA1, THETA2, THETA3, Y_B};
use nalgebra::{Vector3, Vector4};
use std::f64::consts::{PI, TAU};

/// An angle that misses its limit by at most this much (rad) is snapped onto the limit.
pub const ANGLE_TOLERANCE: f64 = 1e-12;
/// A target whose `c3` (eq. 7) exceeds 1 in magnitude by at most this much is treated as on
/// the boundary of the reachable annulus (`c3` is clamped to ±1), so that a target computed
/// from a straight or folded arm is still solved.
pub const REACH_TOLERANCE: f64 = 1e-12;
/// Resolution (m) to which the ends of the feasible track intervals are bisected.
pub const TRACK_TOLERANCE: f64 = 1e-12;

/// Evenly spaced extra cut points of the track search, on top of the closed-form breakpoints.
const SAFETY_SAMPLES: usize = 32;
/// Capacity of the fixed buffers of the track search (breakpoints + samples + ends).
const MAX_POINTS: usize = 80;

/// How [`solve`] chooses the track position `y_b` (the redundant coordinate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackPolicy {
    /// Hold `y_b` at this value (m). With limits on, a value outside the track is an
    /// [`IkError::Track`].
    Fixed(f64),
    /// Keep `y_b` at the given current value (m) when the target is reachable there (within
    /// limits when they are on); otherwise move to the feasible `y_b` closest to it (ties: the
    /// smaller `y_b`). The returned `y_b` lies inside the feasible set, at most
    /// [`TRACK_TOLERANCE`] from its boundary when the current value is outside it.
    Nearest(f64),
    /// The feasible `y_b` maximising [`manipulability`] of the chosen solution. The
    /// manipulability `a2 a3 |s3| |r|` depends on `y_b` only through `t = X² + (Y - y_b)²`, and
    /// its square is a cubic in `t`, so the maximiser over each feasible interval is one of the
    /// interval ends, `u = 0`, or the closed-form stationary points; all are evaluated and the
    /// best wins (ties: the smaller `y_b`).
    Manipulability,
}

/// Options of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Enforce the joint and track limits of the model. When false, every limit (track
    /// included) is ignored and the paper's branch is returned.
    pub limits: bool,
    /// How to choose `y_b`.
    pub track: TrackPolicy,
}

impl Default for IkOptions {
    /// Limits on, stay at `y_b = 0` when possible ([`TrackPolicy::Nearest`]`(0.0)`).
    fn default() -> Self {
        Self {
            limits: true,
            track: TrackPolicy::Nearest(0.0),
        }
    }
}

/// Why a target has no (in-limit) solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// An input is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite {
        /// The input: `target.x`, `target.y`, `target.z`, `y_b`.
        field: &'static str,
    },
    /// The target is outside the annulus the two links can reach from the shoulder.
    #[error(
        "target is {distance:.6} m from the shoulder, outside the reachable annulus \
         [{min:.6}, {max:.6}] m by {by:.6} m ({:.3} mm)",
        .by * 1e3
    )]
    OutOfReach {
        /// Distance from the shoulder (frame 1 origin) to the target, m. For a track search,
        /// at the track position that misses least.
        distance: f64,
        /// Inner radius `|a2 - a3|`, m.
        min: f64,
        /// Outer radius `a2 + a3`, m.
        max: f64,
        /// How far outside the annulus the target is, m (> 0).
        by: f64,
    },
    /// Reachable, but no branch has every joint within its limits; this is the branch whose
    /// worst joint misses least, and that joint.
    #[error(
        "{joint} = {value:.6} rad ({:.3} deg) is outside its limits [{min:.6}, {max:.6}] rad \
         ([{:.3}, {:.3}] deg) by {:.6} rad ({:.3} deg)",
        .value.to_degrees(), .min.to_degrees(), .max.to_degrees(),
        (.min - .value).max(.value - .max), (.min - .value).max(.value - .max).to_degrees()
    )]
    JointLimit {
        /// `theta1`, `theta2` or `theta3`.
        joint: &'static str,
        /// The joint value (the representative closest to the range), rad.
        value: f64,
        /// Lower limit, rad.
        min: f64,
        /// Upper limit, rad.
        max: f64,
    },
    /// A requested track position is outside the track.
    #[error(
        "y_b = {value:.6} m ({:.1} mm) is outside the track [{min:.6}, {max:.6}] m",
        .value * 1e3
    )]
    Track {
        /// Requested `y_b`, m.
        value: f64,
        /// Track start, m.
        min: f64,
        /// Track end, m.
        max: f64,
    },
    /// The target is reachable from some track position, but at none of them within the joint
    /// limits.
    #[error("no track position gives a solution within the joint limits: {reason}")]
    NoTrackPosition {
        /// The track range searched and the nearest miss.
        reason: String,
    },
}

/// Wrap an angle into `(-pi, pi]` (and turn `-0.0` into `0.0`).
pub fn normalize_angle(a: f64) -> f64 {
    let mut x = a.rem_euclid(TAU);
    if x > PI {
        x -= TAU;
    }
    x + 0.0
}

/// Result of fitting an angle into its limit range modulo 2 pi.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fit {
    /// The representative inside the range and its margin to the nearer bound.
    In { value: f64, margin: f64 },
    /// No representative inside: the nearest one and by how much it misses.
    Out { value: f64, miss: f64 },
}

fn fit_angle(a: f64, r: &Range) -> Fit {
    let margin = |v: f64| (v - r.min).min(r.max - v);
    if a >= r.min && a <= r.max {
        return Fit::In {
            value: a,
            margin: margin(a),
        };
    }
    if !(r.min.is_finite() && r.max.is_finite()) {
        // A half-infinite range (spans more than a turn): shift towards the finite bound.
        let v = if a < r.min {
            r.min + (a - r.min).rem_euclid(TAU)
        } else {
            r.max - (r.max - a).rem_euclid(TAU)
        };
        return Fit::In {
            value: v,
            margin: margin(v),
        };
    }
    // Representative in [min, min + 2 pi).
    let v = r.min + (a - r.min).rem_euclid(TAU);
    if v >= r.min && v <= r.max {
        return Fit::In {
            value: v,
            margin: margin(v),
        };
    }
    let above = v - r.max;
    let below = r.min - (v - TAU);
    let (value, miss, bound) = if above <= below {
        (v, above, r.max)
    } else {
        (v - TAU, below, r.min)
    };
    if miss <= ANGLE_TOLERANCE {
        Fit::In {
            value: bound,
            margin: 0.0,
        }
    } else {
        Fit::Out { value, miss }
    }
}

/// The failure of one branch: its worst joint.
#[derive(Debug, Clone, Copy)]
struct Miss {
    joint: usize,
    value: f64,
    miss: f64,
}

/// Fit the three angles of `q` into the model's limits. Ok: the fitted `q` and its smallest
/// margin; Err: the worst joint.
fn fit_arm(m: &Model, q: &Vector4<f64>) -> Result<(Vector4<f64>, f64), Miss> {
    let lim = &m.limits().position;
    let mut out = *q;
    let mut margin = f64::INFINITY;
    let mut worst: Option<Miss> = None;
    for j in [THETA1, THETA2, THETA3] {
        match fit_angle(q[j], &lim[j]) {
            Fit::In { value, margin: mj } => {
                out[j] = value;
                margin = margin.min(mj);
            }
            Fit::Out { value, miss } => {
                if worst.is_none_or(|w| miss > w.miss) {
                    worst = Some(Miss {
                        joint: j,
                        value,
                        miss,
                    });
                }
            }
        }
    }
    match worst {
        Some(w) => Err(w),
        None => Ok((out, margin)),
    }
}

/// `q` with each angle replaced by its representative (mod 2 pi) inside the model's limits,
/// or `None` when some angle or `y_b` is outside. Angles within [`ANGLE_TOLERANCE`] of a bound
/// are snapped onto it; `y_b` is checked exactly.
pub fn fit_to_limits(m: &Model, q: &Vector4<f64>) -> Option<Vector4<f64>> {
    if !m.limits().position[Y_B].contains(q[Y_B], 0.0) {
        return None;
    }
    fit_arm(m, q).ok().map(|(q, _)| q)
}

/// Shoulder-frame quantities of a target at a track position.
#[derive(Debug, Clone, Copy)]
struct Local {
    x: f64,
    u: f64,
    w: f64,
    /// `X² + u² + w²`, squared distance from the shoulder.
    d2: f64,
    /// eq. 7, unclamped.
    c3: f64,
}

fn local(m: &Model, target: &Vector3<f64>, y_b: f64) -> Local {
    let g = m.geometry();
    let x = target.x;
    let u = target.y - y_b;
    let w = target.z - g.d1;
    let d2 = x * x + u * u + w * w;
    let c3 = (d2 - g.a2 * g.a2 - g.a3 * g.a3) / (2.0 * g.a2 * g.a3);
    Local { x, u, w, d2, c3 }
}

fn reachable(l: &Local) -> bool {
    l.c3.abs() <= 1.0 + REACH_TOLERANCE
}

fn out_of_reach(m: &Model, l: &Local) -> IkError {
    let g = m.geometry();
    let distance = l.d2.sqrt();
    let min = (g.a2 - g.a3).abs();
    let max = g.a2 + g.a3;
    let by = if distance > max {
        distance - max
    } else {
        min - distance
    };
    IkError::OutOfReach {
        distance,
        min,
        max,
        by,
    }
}

/// Every closed-form solution at track position `y_b` (see the module docs for the order):
/// `[shoulder (r > 0) & s3 >= 0 (the paper's), shoulder & s3 <= 0, flipped (r < 0) & s3 >= 0,
/// flipped & s3 <= 0]`. All four are `None` when the target is out of reach (outside the
/// annulus `|a2 - a3| .. a2 + a3` around the shoulder, beyond [`REACH_TOLERANCE`]). Limits are
/// not checked; angles are normalised to `(-pi, pi]` and the fourth component is `y_b`.
///
/// On the shoulder's vertical axis (`X = Y - y_b = 0`) theta1 is arbitrary; it is then the
/// value nearest to 0 inside the theta1 limits (0 for Table 2), `pi` more for the flipped pair.
/// With the elbow straight or folded (`s3 = 0`) both elbows coincide.
pub fn branches(m: &Model, target: &Vector3<f64>, y_b: f64) -> [Option<Vector4<f64>>; 4] {
    let l = local(m, target, y_b);
    if !reachable(&l) {
        return [None; 4];
    }
    let g = m.geometry();
    let c3 = l.c3.clamp(-1.0, 1.0);
    let s3_abs = (1.0 - c3 * c3).max(0.0).sqrt();
    let rho2 = l.x * l.x + l.u * l.u;
    let rho = rho2.sqrt();
    let theta1 = if rho2 == 0.0 {
        m.limits().position[THETA1].clamp(0.0)
    } else {
        l.u.atan2(l.x)
    };
    let k1 = g.a2 + g.a3 * c3;
    let mut out = [None; 4];
    for (i, slot) in out.iter_mut().enumerate() {
        let flipped = i >= 2;
        let s3 = if i % 2 == 0 { s3_abs } else { -s3_abs };
        let r = if flipped { -rho } else { rho };
        let k2 = g.a3 * s3;
        let theta2 = (k1 * l.w - k2 * r).atan2(k1 * r + k2 * l.w);
        let theta3 = s3.atan2(c3);
        let t1 = if flipped { theta1 + PI } else { theta1 };
        *slot = Some(Vector4::new(
            normalize_angle(t1),
            normalize_angle(theta2),
            normalize_angle(theta3),
            y_b,
        ));
    }
    out
}

fn check_target(target: &Vector3<f64>) -> Result<(), IkError> {
    for (v, field) in target.iter().zip(["target.x", "target.y", "target.z"]) {
        if !v.is_finite() {
            return Err(IkError::NonFinite { field });
        }
    }
    Ok(())
}

fn joint_limit_error(m: &Model, miss: &Miss) -> IkError {
    let r = m.limits().position[miss.joint];
    IkError::JointLimit {
        joint: JOINT_NAMES[miss.joint],
        value: miss.value,
        min: r.min,
        max: r.max,
    }
}

/// Why one track position fails.
#[derive(Debug, Clone, Copy)]
enum Failure {
    Reach(Local),
    Limit(Miss),
}

/// Branch selection at one track position, without the track check. Inputs finite.
fn select(
    m: &Model,
    target: &Vector3<f64>,
    y_b: f64,
    limits: bool,
) -> Result<Vector4<f64>, Failure> {
    let all = branches(m, target, y_b);
    let Some(paper) = all[0] else {
        return Err(Failure::Reach(local(m, target, y_b)));
    };
    if !limits {
        return Ok(paper);
    }
    let mut best: Option<(f64, Vector4<f64>)> = None;
    let mut nearest: Option<Miss> = None;
    for q in all.iter().flatten() {
        match fit_arm(m, q) {
            Ok((fitted, margin)) => {
                if best.is_none_or(|(b, _)| margin > b) {
                    best = Some((margin, fitted));
                }
            }
            Err(miss) => {
                if nearest.is_none_or(|n| miss.miss < n.miss) {
                    nearest = Some(miss);
                }
            }
        }
    }
    match (best, nearest) {
        (Some((_, q)), _) => Ok(q),
        (None, Some(miss)) => Err(Failure::Limit(miss)),
        // Cannot happen (four branches exist, each in or out); never return an unchecked pose.
        (None, None) => Err(Failure::Reach(local(m, target, y_b))),
    }
}

fn solve_joints(
    m: &Model,
    target: &Vector3<f64>,
    y_b: f64,
    limits: bool,
) -> Result<Vector4<f64>, IkError> {
    select(m, target, y_b, limits).map_err(|f| match f {
        Failure::Reach(l) => out_of_reach(m, &l),
        Failure::Limit(miss) => joint_limit_error(m, &miss),
    })
}

/// Solve at a given track position `y_b`.
///
/// With `limits = false` this is the paper's branch (shoulder not flipped, `s3 >= 0` as in
/// eq. 8), angles in `(-pi, pi]`. With `limits = true`, `y_b` must lie on the track and the
/// result is the branch with every joint within its limits; when several are, the one with the
/// largest margin (smallest distance of any joint to its nearer bound, rad) wins, ties going to
/// the lower branch index of [`branches`]. When none is, the error names the branch whose worst
/// joint misses least.
pub fn solve_at(
    m: &Model,
    target: &Vector3<f64>,
    y_b: f64,
    limits: bool,
) -> Result<Vector4<f64>, IkError> {
    check_target(target)?;
    if !y_b.is_finite() {
        return Err(IkError::NonFinite { field: "y_b" });
    }
    if limits {
        let track = m.limits().position[Y_B];
        if !track.contains(y_b, 0.0) {
            return Err(IkError::Track {
                value: y_b,
                min: track.min,
                max: track.max,
            });
        }
    }
    solve_joints(m, target, y_b, limits)
}

/// Solve with the track position chosen by `opts.track` (see [`TrackPolicy`]).
///
/// A returned solution satisfies `m.limits().position[i].contains(q[i], 0.0)` for every
/// coordinate when `opts.limits` is on. Deterministic: the same inputs give bit-identical
/// results.
pub fn solve(m: &Model, target: &Vector3<f64>, opts: &IkOptions) -> Result<Vector4<f64>, IkError> {
    check_target(target)?;
    match opts.track {
        TrackPolicy::Fixed(y) => solve_at(m, target, y, opts.limits),
        TrackPolicy::Nearest(current) => {
            if !current.is_finite() {
                return Err(IkError::NonFinite { field: "y_b" });
            }
            let first = solve_at(m, target, current, opts.limits);
            if first.is_ok() {
                return first;
            }
            let scan = scan(
                m,
                target,
                opts.limits,
                &search_domain(m, target, opts.limits),
            )?;
            let mut best: Option<(f64, f64)> = None; // (distance, y_b)
            for (lo, hi) in scan.intervals() {
                for y in [*lo, *hi] {
                    let d = (y - current).abs();
                    if best.is_none_or(|(bd, by)| d < bd || (d == bd && y < by)) {
                        best = Some((d, y));
                    }
                }
            }
            match best {
                Some((_, y)) => solve_joints(m, target, y, opts.limits),
                None => Err(scan.failure(m, target, opts.limits)),
            }
        }
        TrackPolicy::Manipulability => {
            let scan = scan(
                m,
                target,
                opts.limits,
                &search_domain(m, target, opts.limits),
            )?;
            let mut best: Option<(f64, Vector4<f64>)> = None;
            for (lo, hi) in scan.intervals() {
                for y in manipulability_candidates(m, target, *lo, *hi)
                    .iter()
                    .flatten()
                {
                    let Ok(q) = solve_joints(m, target, *y, opts.limits) else {
                        continue;
                    };
                    let mu = manipulability(m, &q);
                    if best.is_none_or(|(bm, bq)| mu > bm || (mu == bm && q[Y_B] < bq[Y_B])) {
                        best = Some((mu, q));
                    }
                }
            }
            match best {
                Some((_, q)) => Ok(q),
                None => Err(scan.failure(m, target, opts.limits)),
            }
        }
    }
}

/// The feasible track positions for `target`: the sorted, disjoint closed intervals of `y_b`
/// at which [`solve_at`] succeeds (with `limits` on: within the track and every joint limit;
/// off: reachable anywhere on the line). Each interval end is a verified feasible position
/// within [`TRACK_TOLERANCE`] of the true boundary; an isolated feasible position is a
/// zero-length interval. Empty when no position works.
pub fn feasible_track(
    m: &Model,
    target: &Vector3<f64>,
    limits: bool,
) -> Result<Vec<Range>, IkError> {
    check_target(target)?;
    let scan = scan(m, target, limits, &search_domain(m, target, limits))?;
    Ok(scan
        .intervals()
        .iter()
        .map(|(lo, hi)| Range::new(*lo, *hi))
        .collect())
}

/// Feasible base offsets `v` for `target` over `domain`, ignoring the track limit (the joint
/// limits still apply when `limits`): the workspace maps use it with a target at `Y = 0` to
/// get, per vertical column, every base position that reaches it. Pushes into `out`.
pub(crate) fn feasible_offsets(
    m: &Model,
    target: &Vector3<f64>,
    limits: bool,
    domain: &Range,
    out: &mut Vec<Range>,
) {
    if let Ok(scan) = scan(m, target, limits, domain) {
        out.extend(scan.intervals().iter().map(|(lo, hi)| Range::new(*lo, *hi)));
    }
}

/// Track positions worth searching: the track (when limits are on) intersected with the
/// positions from which the target can be within reach at all.
fn search_domain(m: &Model, target: &Vector3<f64>, limits: bool) -> Range {
    let g = m.geometry();
    let reach = (g.a2 + g.a3) * (1.0 + 1e-9) + 1e-12;
    let mut d = Range::new(target.y - reach, target.y + reach);
    if limits {
        let track = m.limits().position[Y_B];
        d = Range::new(d.min.max(track.min), d.max.min(track.max));
    }
    d
}

/// A fixed-capacity list of track positions.
#[derive(Debug, Clone, Copy)]
struct Points {
    v: [f64; MAX_POINTS],
    n: usize,
}

impl Points {
    fn new() -> Self {
        Self {
            v: [0.0; MAX_POINTS],
            n: 0,
        }
    }
    fn push(&mut self, y: f64, domain: &Range) {
        if y.is_finite() && domain.contains(y, 0.0) && self.n < MAX_POINTS {
            self.v[self.n] = y;
            self.n += 1;
        }
    }
    fn sort_dedup(&mut self) {
        let s = &mut self.v[..self.n];
        s.sort_unstable_by(f64::total_cmp);
        let mut k = 0;
        for i in 0..self.n {
            if k == 0 || self.v[i] > self.v[k - 1] {
                self.v[k] = self.v[i];
                k += 1;
            }
        }
        self.n = k;
    }
    fn as_slice(&self) -> &[f64] {
        &self.v[..self.n]
    }
}

/// Push `y_b = Y - u` for `u = ±sqrt(t)`, `t >= 0`.
fn push_pm(p: &mut Points, target_y: f64, t: f64, domain: &Range) {
    if t >= 0.0 {
        let u = t.sqrt();
        p.push(target_y - u, domain);
        p.push(target_y + u, domain);
    }
}

/// The closed-form `y_b` at which feasibility can change, plus the domain ends and evenly
/// spaced safety samples.
fn breakpoints(m: &Model, target: &Vector3<f64>, limits: bool, domain: &Range) -> Points {
    let g = m.geometry();
    let (a2, a3) = (g.a2, g.a3);
    let x = target.x;
    let w = target.z - g.d1;
    let ty = target.y;
    let mut p = Points::new();
    p.push(domain.min, domain);
    p.push(domain.max, domain);
    // u = 0: theta1 jumps by pi there when X < 0, and is free when X = 0.
    p.push(ty, domain);
    // Reach: |c3| = 1 + REACH_TOLERANCE, i.e. X² + u² + w² = a2² + a3² ± 2 a2 a3 (1 + tol).
    for c in [1.0 + REACH_TOLERANCE, -1.0 - REACH_TOLERANCE] {
        let d2 = a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * c;
        push_pm(&mut p, ty, d2 - x * x - w * w, domain);
    }
    if limits {
        let lim = &m.limits().position;
        // theta3 = b: X² + u² + w² = a2² + a3² + 2 a2 a3 cos b.
        for b in [lim[THETA3].min, lim[THETA3].max] {
            if b.is_finite() {
                let d2 = a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * b.cos();
                push_pm(&mut p, ty, d2 - x * x - w * w, domain);
            }
        }
        // theta2 = b: (r - a2 cos b)² + (w - a2 sin b)² = a3², rho = |r| = sqrt(X² + u²).
        for b in [lim[THETA2].min, lim[THETA2].max] {
            if b.is_finite() {
                let (sb, cb) = b.sin_cos();
                let rad = a3 * a3 - (w - a2 * sb).powi(2);
                if rad >= 0.0 {
                    for r in [a2 * cb + rad.sqrt(), a2 * cb - rad.sqrt()] {
                        push_pm(&mut p, ty, r * r - x * x, domain);
                    }
                }
            }
        }
        // theta1 = b (mod pi for the flipped shoulder): u cos b = X sin b.
        for b in [lim[THETA1].min, lim[THETA1].max] {
            if b.is_finite() {
                let (sb, cb) = b.sin_cos();
                if cb.abs() > 1e-12 {
                    p.push(ty - x * sb / cb, domain);
                }
            }
        }
    }
    let span = domain.span();
    for k in 1..=SAFETY_SAMPLES {
        p.push(
            domain.min + span * k as f64 / (SAFETY_SAMPLES + 1) as f64,
            domain,
        );
    }
    p.sort_dedup();
    p
}

/// The result of a track search.
#[derive(Debug, Clone, Copy)]
struct Scan {
    ivals: [(f64, f64); MAX_POINTS],
    n: usize,
    domain: Range,
    /// The smallest joint-limit miss seen: (miss rad, y_b, error).
    nearest: Option<(f64, f64, Miss)>,
}

impl Scan {
    fn intervals(&self) -> &[(f64, f64)] {
        &self.ivals[..self.n]
    }

    /// The error when no interval was found.
    fn failure(&self, m: &Model, target: &Vector3<f64>, limits: bool) -> IkError {
        if let Some((_, y, miss)) = self.nearest {
            return IkError::NoTrackPosition {
                reason: format!(
                    "searched y_b in [{:.6}, {:.6}] m (the track within reach); nearest miss \
                     at y_b = {y:.6} m: {}",
                    self.domain.min,
                    self.domain.max,
                    joint_limit_error(m, &miss)
                ),
            };
        }
        // Out of reach everywhere: report the track position that misses least. The distance
        // is smallest at y_b = Y (clamped to the track); if the target is too close there, it
        // is too close everywhere, and the farthest track end misses least.
        let track = if limits {
            m.limits().position[Y_B]
        } else {
            Range::new(f64::NEG_INFINITY, f64::INFINITY)
        };
        let y_near = track.clamp(target.y);
        let near = local(m, target, y_near);
        let g = m.geometry();
        if near.d2.sqrt() > g.a2 + g.a3 || !(track.min.is_finite() && track.max.is_finite()) {
            return out_of_reach(m, &near);
        }
        let far = if (track.min - target.y).abs() > (track.max - target.y).abs() {
            track.min
        } else {
            track.max
        };
        out_of_reach(m, &local(m, target, far))
    }
}

/// Bisect between an infeasible and a feasible position; returns a feasible one within
/// [`TRACK_TOLERANCE`] of the boundary.
fn refine(mut bad: f64, mut good: f64, feasible: &impl Fn(f64) -> bool) -> f64 {
    for _ in 0..200 {
        if (good - bad).abs() <= TRACK_TOLERANCE {
            break;
        }
        let mid = 0.5 * (bad + good);
        if mid == bad || mid == good {
            break;
        }
        if feasible(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    good
}

fn scan(m: &Model, target: &Vector3<f64>, limits: bool, domain: &Range) -> Result<Scan, IkError> {
    check_target(target)?;
    let mut s = Scan {
        ivals: [(0.0, 0.0); MAX_POINTS],
        n: 0,
        domain: *domain,
        nearest: None,
    };
    if domain
        .min
        .partial_cmp(&domain.max)
        .is_none_or(|o| o.is_gt())
    {
        return Ok(s);
    }
    let pts = breakpoints(m, target, limits, domain);
    let p = pts.as_slice();
    let nearest = std::cell::Cell::new(None::<(f64, f64, Miss)>);
    let eval = |y: f64| -> bool {
        match select(m, target, y, limits) {
            Ok(_) => true,
            Err(Failure::Limit(miss)) => {
                if nearest.get().is_none_or(|(n, _, _)| miss.miss < n) {
                    nearest.set(Some((miss.miss, y, miss)));
                }
                false
            }
            Err(Failure::Reach(_)) => false,
        }
    };
    let feasible = |y: f64| select(m, target, y, limits).is_ok();
    // Walk the atoms p0, (p0, p1), p1, ..., p_last in order: even atoms are the points, odd
    // atoms the open pieces between them (tested at their midpoints). `start` is the low end
    // of the interval being built.
    let n = p.len();
    let mut start: Option<f64> = None;
    for k in 0..(2 * n).saturating_sub(1) {
        let i = k / 2;
        let is_point = k % 2 == 0;
        let at = if is_point {
            p[i]
        } else {
            0.5 * (p[i] + p[i + 1])
        };
        let ok = eval(at);
        match (ok, start) {
            (true, None) => {
                // A point opens at itself; a piece after a failed point opens just above it.
                start = Some(if is_point {
                    at
                } else {
                    refine(p[i], at, &feasible)
                });
            }
            (false, Some(lo)) => {
                // A failed point closes the piece before it just below itself; a failed piece
                // closes at the point before it.
                let hi = if is_point {
                    refine(at, 0.5 * (p[i - 1] + at), &feasible)
                } else {
                    p[i]
                };
                s.push(lo, hi);
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(lo), Some(&hi)) = (start, p.last()) {
        s.push(lo, hi);
    }
    s.nearest = nearest.get();
    Ok(s)
}

impl Scan {
    fn push(&mut self, lo: f64, hi: f64) {
        if self.n < MAX_POINTS {
            self.ivals[self.n] = (lo, hi);
            self.n += 1;
        }
    }
}

/// Candidate maximisers of the manipulability over the feasible interval `[lo, hi]`: its ends,
/// `u = 0`, and the stationary points of `t (1 - c3(t)²)`, `t = X² + u²` (see
/// [`TrackPolicy::Manipulability`]).
fn manipulability_candidates(
    m: &Model,
    target: &Vector3<f64>,
    lo: f64,
    hi: f64,
) -> [Option<f64>; 7] {
    let g = m.geometry();
    let (a2, a3) = (g.a2, g.a3);
    let x = target.x;
    let w = target.z - g.d1;
    let inside = |y: f64| (y > lo && y < hi).then_some(y);
    let mut out = [Some(lo), Some(hi), inside(target.y), None, None, None, None];
    // c3 = (t + w² - A)/B; d/dt [t (1 - c3²)] = 0  <=>  3 c3² + 2 beta c3 - 1 = 0,
    // beta = (A - w²)/B.
    let big_a = a2 * a2 + a3 * a3;
    let big_b = 2.0 * a2 * a3;
    let beta = (big_a - w * w) / big_b;
    let root = (beta * beta + 3.0).sqrt();
    let mut k = 3;
    for c in [(-beta + root) / 3.0, (-beta - root) / 3.0] {
        let t = big_b * c - w * w + big_a;
        let rad = t - x * x;
        if rad >= 0.0 {
            let u = rad.sqrt();
            out[k] = inside(target.y - u);
            out[k + 1] = inside(target.y + u);
        }
        k += 2;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::tool_position;
    use crate::model::{ModelParams, NDOF};
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
    use std::f64::consts::FRAC_PI_2;

    fn config(cases: u32) -> Config {
        Config {
            cases,
            rng_algorithm: RngAlgorithm::ChaCha,
            rng_seed: RngSeed::Fixed(0x1c_0de),
            failure_persistence: None,
            ..Config::default()
        }
    }

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    /// Configurations strictly inside Table 2's limits.
    fn q_in_limits() -> impl Strategy<Value = Vector4<f64>> {
        (0.0..PI, 0.0..FRAC_PI_2, deg(10.0)..deg(120.0), 0.0..0.54f64)
            .prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d))
    }

    /// Any configuration, angles over a full turn.
    fn q_any() -> impl Strategy<Value = Vector4<f64>> {
        (-PI..PI, -PI..PI, -PI..PI, -1.0..1.0f64).prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d))
    }

    /// Targets: half from in-limit poses (always feasible somewhere), half from a box around
    /// the workspace (about one in six feasible).
    fn targets() -> impl Strategy<Value = Vector3<f64>> {
        let m = Model::default();
        prop_oneof![
            q_in_limits().prop_map(move |q| tool_position(&m, &q)),
            (-0.35..0.35, -0.3..0.9, -0.25..0.45f64).prop_map(|(x, y, z)| Vector3::new(x, y, z)),
        ]
    }

    fn assert_in_limits(m: &Model, q: &Vector4<f64>) -> Result<(), TestCaseError> {
        for i in 0..NDOF {
            prop_assert!(
                m.limits().position[i].contains(q[i], 0.0),
                "{} = {} outside {:?}",
                JOINT_NAMES[i],
                q[i],
                m.limits().position[i]
            );
        }
        Ok(())
    }

    fn dist(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        (a - b).norm()
    }

    fn pos1() -> Vector3<f64> {
        Vector3::new(0.31, 0.0, 0.10)
    }

    fn pos2() -> Vector3<f64> {
        Vector3::new(0.251, 0.645, 0.175)
    }

    proptest! {
        #![proptest_config(config(256))]

        /// FK(IK(FK(q))) = FK(q) for q inside the limits, at the same y_b and with every policy.
        #[test]
        fn fk_of_ik_is_the_target(q in q_in_limits(), current in -0.2..0.8f64) {
            let m = Model::default();
            let p = tool_position(&m, &q);
            let at = solve_at(&m, &p, q[Y_B], true).expect("in-limit pose solves at its own y_b");
            prop_assert!(dist(&tool_position(&m, &at), &p) < 1e-9);
            assert_in_limits(&m, &at)?;
            // Inside Table 2 only one branch is in limits (s3 > 0, shoulder not flipped), so the
            // pose itself comes back.
            prop_assert!((at - q).abs().max() < 1e-7, "{at} vs {q}");
            for track in [TrackPolicy::Fixed(q[Y_B]), TrackPolicy::Nearest(current), TrackPolicy::Manipulability] {
                let sol = solve(&m, &p, &IkOptions { limits: true, track }).expect("reachable");
                prop_assert!(dist(&tool_position(&m, &sol), &p) < 1e-9, "{track:?}");
                assert_in_limits(&m, &sol)?;
            }
        }

        /// Every branch reproduces the target, is normalised, and one of them is the pose.
        #[test]
        fn every_branch_reaches_the_target(q in q_any()) {
            let m = Model::default();
            let p = tool_position(&m, &q);
            let all = branches(&m, &p, q[Y_B]);
            let mut found = false;
            for b in all {
                let b = b.expect("a pose's own target is within reach");
                prop_assert!(dist(&tool_position(&m, &b), &p) < 1e-9, "{b}");
                for j in [THETA1, THETA2, THETA3] {
                    prop_assert!(b[j] > -PI && b[j] <= PI);
                }
                prop_assert_eq!(b[Y_B], q[Y_B]);
                let diff = (0..3).map(|j| normalize_angle(b[j] - q[j]).abs()).fold(0.0, f64::max);
                found |= diff < 1e-6;
            }
            // Away from the singularities the four branches include the pose itself.
            let g = m.geometry();
            let r = g.a2 * q[1].cos() + g.a3 * (q[1] + q[2]).cos();
            if q[2].sin().abs() > 1e-3 && r.abs() > 1e-3 {
                prop_assert!(found, "{q} not among {all:?}");
            }
            // With limits off, solve_at is the paper's branch.
            prop_assert_eq!(solve_at(&m, &p, q[Y_B], false).ok(), all[0]);
        }

        /// The policies keep every limit on random targets and do what they say.
        #[test]
        fn track_policies_respect_limits(target in targets(), current in -0.1..0.65f64) {
            let m = Model::default();
            let ivals = feasible_track(&m, &target, true).expect("finite");
            let nearest = solve(&m, &target, &IkOptions { limits: true, track: TrackPolicy::Nearest(current) });
            let best = solve(&m, &target, &IkOptions { limits: true, track: TrackPolicy::Manipulability });
            prop_assert_eq!(nearest.is_ok(), !ivals.is_empty());
            prop_assert_eq!(best.is_ok(), !ivals.is_empty());
            let (Ok(qn), Ok(qm)) = (nearest, best) else { return Ok(()); };
            for q in [qn, qm] {
                assert_in_limits(&m, &q)?;
                prop_assert!(dist(&tool_position(&m, &q), &target) < 1e-9);
                prop_assert!(ivals.iter().any(|r| r.contains(q[Y_B], 0.0)));
            }
            // Nearest: current if it works, else no feasible sample is closer.
            if solve_at(&m, &target, current, true).is_ok() {
                prop_assert_eq!(qn[Y_B], current);
            } else {
                let d = (qn[Y_B] - current).abs();
                for k in 0..=2000 {
                    let y = 0.54 * k as f64 / 2000.0;
                    if (y - current).abs() < d - 1e-9 {
                        prop_assert!(solve_at(&m, &target, y, true).is_err(), "{y} is closer than {}", qn[Y_B]);
                    }
                }
            }
            // Manipulability: no feasible sample beats it.
            let mu = manipulability(&m, &qm);
            for k in 0..=2000 {
                let y = 0.54 * k as f64 / 2000.0;
                if let Ok(q) = solve_at(&m, &target, y, true) {
                    prop_assert!(manipulability(&m, &q) <= mu + 1e-15, "y_b = {y} beats {}", qm[Y_B]);
                }
            }
        }

        /// The intervals agree with brute-force sampling of the track.
        #[test]
        fn feasible_track_matches_dense_sampling(target in targets()) {
            let m = Model::default();
            let ivals = feasible_track(&m, &target, true).expect("finite");
            for w in ivals.windows(2) {
                prop_assert!(w[0].max < w[1].min, "sorted and disjoint: {ivals:?}");
            }
            for r in &ivals {
                prop_assert!(r.min <= r.max);
                prop_assert!(solve_at(&m, &target, r.min, true).is_ok());
                prop_assert!(solve_at(&m, &target, r.max, true).is_ok());
            }
            for k in 0..=5000 {
                let y = 0.54 * k as f64 / 5000.0;
                let inside = ivals.iter().any(|r| r.contains(y, 0.0));
                let near_end = ivals.iter().any(|r| (y - r.min).abs() < 1e-9 || (y - r.max).abs() < 1e-9);
                if !near_end {
                    prop_assert_eq!(inside, solve_at(&m, &target, y, true).is_ok(), "y_b = {}", y);
                }
            }
        }
    }

    #[test]
    fn derivation_is_eq12_and_corrected_eq13() {
        let m = Model::default();
        let g = *m.geometry();
        let q = Vector4::new(0.4, 0.3, 1.1, 0.2);
        let p = tool_position(&m, &q);
        let (u, w) = (p.y - q[Y_B], p.z - g.d1);
        let r = (p.x * p.x + u * u).sqrt();
        let (s3, c3) = q[THETA3].sin_cos();
        let d = g.a2 * g.a2 + g.a3 * g.a3 + 2.0 * g.a2 * g.a3 * c3;
        let c2 = (r * (g.a2 + g.a3 * c3) + w * g.a3 * s3) / d; // eq. 12
        let s2 = (w * (g.a2 + g.a3 * c3) - r * g.a3 * s3) / d; // eq. 13, corrected
        assert_abs_diff_eq!(c2, q[THETA2].cos(), epsilon = 1e-14);
        assert_abs_diff_eq!(s2, q[THETA2].sin(), epsilon = 1e-14);
    }

    #[test]
    fn paper_eq13_is_wrong() {
        // eq. 13 as printed: s2 = ((Z - d1)(a2 + a3 c3) + r a3 s3) / D.
        let m = Model::default();
        let g = *m.geometry();
        let q = Vector4::new(0.0, 0.3, 1.1, 0.0);
        let p = tool_position(&m, &q);
        let (r, w) = (p.x, p.z - g.d1);
        let (s3, c3) = q[THETA3].sin_cos();
        let d = g.a2 * g.a2 + g.a3 * g.a3 + 2.0 * g.a2 * g.a3 * c3;
        let c2 = (r * (g.a2 + g.a3 * c3) + w * g.a3 * s3) / d;
        let s2_paper = (w * (g.a2 + g.a3 * c3) + r * g.a3 * s3) / d;
        let paper = Vector4::new(0.0, s2_paper.atan2(c2), q[THETA3], 0.0);
        // The printed sign misses the target by centimetres; ours is exact.
        assert!(dist(&tool_position(&m, &paper), &p) > 0.05);
        let ours = solve_at(&m, &p, 0.0, true).expect("in limits");
        assert!(dist(&tool_position(&m, &ours), &p) < 1e-12);
    }

    #[test]
    fn paper_pos1_needs_theta3_zero() {
        let m = Model::default();
        // Pos1 = [31, 0, 10] cm is the stretched arm at y_b = 0: theta = [0, 0, 0].
        let free = solve_at(&m, &pos1(), 0.0, false).expect("limits off");
        assert_abs_diff_eq!(free, Vector4::zeros(), epsilon = 1e-7);
        assert!(dist(&tool_position(&m, &free), &pos1()) < 1e-12);
        // Every other y_b puts it out of reach (it is at a2 + a3 from the shoulder), and
        // theta3 = 0 is below Table 2's 10 deg.
        match solve_at(&m, &pos1(), 0.0, true) {
            Err(IkError::JointLimit {
                joint, value, min, ..
            }) => {
                assert_eq!(joint, "theta3");
                assert_abs_diff_eq!(value, 0.0, epsilon = 1e-6);
                assert_abs_diff_eq!(min, deg(10.0), epsilon = 1e-15);
            }
            other => panic!("expected a theta3 limit, got {other:?}"),
        }
        assert!(feasible_track(&m, &pos1(), true)
            .expect("finite")
            .is_empty());
        let err = solve(&m, &pos1(), &IkOptions::default()).expect_err("not in limits");
        let msg = err.to_string();
        assert!(matches!(err, IkError::NoTrackPosition { .. }), "{msg}");
        assert!(
            msg.contains("theta3") && msg.contains("10.000 deg"),
            "{msg}"
        );
        let far = solve_at(&m, &pos1(), 0.1, true).expect_err("out of reach at y_b = 0.1");
        assert!(matches!(far, IkError::OutOfReach { .. }));
        // Without limits only a sliver around y_b = 0 reaches it (REACH_TOLERANCE wide).
        let free_track = feasible_track(&m, &pos1(), false).expect("finite");
        assert_eq!(free_track.len(), 1);
        assert!(free_track[0].min.abs() < 1e-6 && free_track[0].max.abs() < 1e-6);
    }

    #[test]
    fn paper_pos2_is_reachable_only_near_the_track_end() {
        let m = Model::default();
        // Pos2 = [25.1, 64.5, 17.5] cm is beyond reach from y_b = 0 ...
        let err = solve_at(&m, &pos2(), 0.0, true).expect_err("too far at y_b = 0");
        assert!(matches!(err, IkError::OutOfReach { by, .. } if by > 0.38));
        // ... reachable from y_b >= 0.4792 m, and within Table 2's limits for
        // y_b in [0.48146, 0.49710] m: below, theta3 < 10 deg; above, theta2 < 0.
        let ivals = feasible_track(&m, &pos2(), true).expect("finite");
        assert_eq!(ivals.len(), 1, "{ivals:?}");
        assert_abs_diff_eq!(ivals[0].min, 0.481_461_710, epsilon = 1e-8);
        assert_abs_diff_eq!(ivals[0].max, 0.497_101_785, epsilon = 1e-8);
        let lo = solve_at(&m, &pos2(), ivals[0].min, true).expect("feasible end");
        assert_abs_diff_eq!(lo[THETA3], deg(10.0), epsilon = 1e-9);
        let hi = solve_at(&m, &pos2(), ivals[0].max, true).expect("feasible end");
        assert_abs_diff_eq!(hi[THETA2], 0.0, epsilon = 1e-9);
        assert!(matches!(
            solve_at(&m, &pos2(), ivals[0].min - 1e-6, true),
            Err(IkError::JointLimit {
                joint: "theta3",
                ..
            })
        ));
        assert!(matches!(
            solve_at(&m, &pos2(), ivals[0].max + 1e-6, true),
            Err(IkError::JointLimit {
                joint: "theta2",
                ..
            })
        ));
        // Nearest(0) moves the carriage to the closest feasible end.
        let q = solve(&m, &pos2(), &IkOptions::default()).expect("feasible");
        assert_abs_diff_eq!(q[Y_B], ivals[0].min, epsilon = 0.0);
        assert!(dist(&tool_position(&m, &q), &pos2()) < 1e-12);
        // With the limits off every y_b from 0.47925 to 0.81075 m reaches it.
        let free = feasible_track(&m, &pos2(), false).expect("finite");
        assert_eq!(free.len(), 1);
        assert_abs_diff_eq!(free[0].min, 0.479_247_172, epsilon = 1e-8);
        assert_abs_diff_eq!(free[0].max, 0.810_752_828, epsilon = 1e-8);
        let q = solve_at(&m, &pos2(), 0.5, false).expect("limits off");
        assert!(dist(&tool_position(&m, &q), &pos2()) < 1e-12);
    }

    #[test]
    fn joint_limit_error_names_joint_and_bound() {
        let m = Model::default();
        // theta2 = -20 deg (below 0) with everything else fine.
        let q = Vector4::new(deg(30.0), deg(-20.0), deg(60.0), 0.1);
        let p = tool_position(&m, &q);
        let err = solve_at(&m, &p, 0.1, true).expect_err("theta2 below its limit");
        match err {
            IkError::JointLimit {
                joint,
                value,
                min,
                max,
            } => {
                assert_eq!(joint, "theta2");
                assert_abs_diff_eq!(value, deg(-20.0), epsilon = 1e-12);
                assert_eq!((min, max), (0.0, FRAC_PI_2));
            }
            ref other => panic!("{other:?}"),
        }
        let msg = err.to_string();
        assert!(
            msg.contains("theta2 = -0.349066 rad (-20.000 deg)"),
            "{msg}"
        );
        assert!(
            msg.contains("[0.000000, 1.570796] rad ([0.000, 90.000] deg)"),
            "{msg}"
        );
        assert!(msg.contains("by 0.349066 rad (20.000 deg)"), "{msg}");
    }

    #[test]
    fn joint_limit_reports_the_branch_that_misses_least() {
        let m = Model::default();
        // theta3 = 125 deg: the paper's branch misses theta3's 120 deg by 5 deg; the elbow-down
        // branch misses by far more. The report is the 5 deg one.
        let q = Vector4::new(deg(20.0), deg(30.0), deg(125.0), 0.0);
        let p = tool_position(&m, &q);
        match solve_at(&m, &p, 0.0, true) {
            Err(IkError::JointLimit {
                joint, value, max, ..
            }) => {
                assert_eq!(joint, "theta3");
                assert_abs_diff_eq!(value, deg(125.0), epsilon = 1e-9);
                assert_abs_diff_eq!(max, deg(120.0), epsilon = 1e-15);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn out_of_reach_says_by_how_much() {
        let m = Model::default();
        // 0.5 m straight ahead of the shoulder: 0.19 m beyond a2 + a3 = 0.31 m.
        let p = Vector3::new(0.5, 0.0, 0.10);
        let err = solve_at(&m, &p, 0.0, false).expect_err("too far");
        match err {
            IkError::OutOfReach {
                distance,
                min,
                max,
                by,
            } => {
                assert_abs_diff_eq!(distance, 0.5, epsilon = 1e-15);
                assert_abs_diff_eq!(min, 0.01, epsilon = 1e-15);
                assert_abs_diff_eq!(max, 0.31, epsilon = 1e-15);
                assert_abs_diff_eq!(by, 0.19, epsilon = 1e-15);
            }
            ref other => panic!("{other:?}"),
        }
        assert!(
            err.to_string().contains("by 0.190000 m (190.000 mm)"),
            "{err}"
        );
        // Inside the inner radius |a2 - a3| = 1 cm.
        let near = Vector3::new(0.004, 0.0, 0.10);
        match solve_at(&m, &near, 0.0, false) {
            Err(IkError::OutOfReach { by, .. }) => assert_abs_diff_eq!(by, 0.006, epsilon = 1e-15),
            other => panic!("{other:?}"),
        }
        assert_eq!(branches(&m, &near, 0.0), [None; 4]);
        // Along the whole track: the miss at the closest track position (y_b = Y clamped).
        let p = Vector3::new(0.5, 0.2, 0.10);
        match solve(
            &m,
            &p,
            &IkOptions {
                limits: true,
                track: TrackPolicy::Manipulability,
            },
        ) {
            Err(IkError::OutOfReach { by, .. }) => assert_abs_diff_eq!(by, 0.19, epsilon = 1e-12),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn track_and_non_finite_errors() {
        let m = Model::default();
        let p = Vector3::new(0.2, 0.1, 0.2);
        let fixed = IkOptions {
            limits: true,
            track: TrackPolicy::Fixed(0.6),
        };
        let err = solve(&m, &p, &fixed).expect_err("outside the track");
        assert_eq!(
            err,
            IkError::Track {
                value: 0.6,
                min: 0.0,
                max: 0.54
            }
        );
        assert!(err
            .to_string()
            .contains("y_b = 0.600000 m (600.0 mm) is outside the track [0.000000, 0.540000] m"));
        // With the limits off the track bound is ignored too.
        let free = IkOptions {
            limits: false,
            track: TrackPolicy::Fixed(0.6),
        };
        let q = solve(&m, &Vector3::new(0.2, 0.6, 0.2), &free).expect("limits off");
        assert_eq!(q[Y_B], 0.6);
        let nan = Vector3::new(0.2, f64::NAN, 0.2);
        assert_eq!(
            solve(&m, &nan, &IkOptions::default()),
            Err(IkError::NonFinite { field: "target.y" })
        );
        assert_eq!(
            solve_at(&m, &p, f64::INFINITY, true),
            Err(IkError::NonFinite { field: "y_b" })
        );
        let bad_current = IkOptions {
            limits: true,
            track: TrackPolicy::Nearest(f64::NAN),
        };
        assert_eq!(
            solve(&m, &p, &bad_current),
            Err(IkError::NonFinite { field: "y_b" })
        );
    }

    #[test]
    fn nearest_keeps_the_current_track_position() {
        let m = Model::default();
        let q = Vector4::new(deg(60.0), deg(30.0), deg(70.0), 0.3);
        let p = tool_position(&m, &q);
        let sol = solve(
            &m,
            &p,
            &IkOptions {
                limits: true,
                track: TrackPolicy::Nearest(0.3),
            },
        )
        .expect("reachable at 0.3");
        assert_eq!(sol[Y_B], 0.3);
        assert_abs_diff_eq!(sol, q, epsilon = 1e-12);
    }

    #[test]
    fn solutions_at_a_limit_are_snapped_inside() {
        let m = Model::default();
        // A pose exactly on three limits: rounding in the closed form must not reject it.
        let q = Vector4::new(0.0, 0.0, deg(10.0), 0.0);
        let p = tool_position(&m, &q);
        let sol = solve_at(&m, &p, 0.0, true).expect("on the limits");
        for i in 0..NDOF {
            assert!(m.limits().position[i].contains(sol[i], 0.0));
        }
        assert!(dist(&tool_position(&m, &sol), &p) < 1e-12);
        let q = Vector4::new(PI, FRAC_PI_2, deg(120.0), 0.54);
        let p = tool_position(&m, &q);
        let sol = solve_at(&m, &p, 0.54, true).expect("on the upper limits");
        assert!(dist(&tool_position(&m, &sol), &p) < 1e-12);
    }

    #[test]
    fn limits_are_checked_modulo_a_turn() {
        // theta1 limited to [90, 270] deg: a target behind the chair on the -y side has
        // atan2 = -135 deg, which is 225 deg inside the range; the result is that representative.
        let mut params = ModelParams::default();
        params.limits.position[THETA1] = Range::new(deg(90.0), deg(270.0));
        let m = Model::new(params).expect("valid");
        let q = Vector4::new(deg(225.0), deg(20.0), deg(50.0), 0.2);
        let p = tool_position(&m, &q);
        let sol = solve_at(&m, &p, 0.2, true).expect("inside modulo 2 pi");
        assert_abs_diff_eq!(sol[THETA1], deg(225.0), epsilon = 1e-12);
        assert!(m.limits().position[THETA1].contains(sol[THETA1], 0.0));
        assert!(dist(&tool_position(&m, &sol), &p) < 1e-12);
        // branches() itself stays in (-pi, pi].
        let b0 = branches(&m, &p, 0.2)[0].expect("reachable");
        assert_abs_diff_eq!(b0[THETA1], deg(-135.0), epsilon = 1e-12);
        // Out by 10 deg across the wrap: reported against the nearer bound.
        let q = Vector4::new(deg(-80.0), deg(20.0), deg(50.0), 0.2);
        match solve_at(&m, &tool_position(&m, &q), 0.2, true) {
            Err(IkError::JointLimit { joint, value, .. }) => {
                assert_eq!(joint, "theta1");
                assert_abs_diff_eq!(value, deg(280.0), epsilon = 1e-9);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn several_branches_in_limits_pick_the_largest_margin() {
        // Wide limits: all four branches are in; the choice is the largest margin, stable.
        let mut params = ModelParams::default();
        params.limits.position[THETA1] = Range::new(-PI, PI);
        params.limits.position[THETA2] = Range::new(-PI, PI);
        params.limits.position[THETA3] = Range::new(-PI, PI);
        let m = Model::new(params).expect("valid");
        let p = Vector3::new(0.1, 0.15, 0.25);
        let all = branches(&m, &p, 0.0);
        let margin = |q: &Vector4<f64>| {
            (0..3)
                .map(|j| PI - q[j].abs())
                .fold(f64::INFINITY, f64::min)
        };
        let best = all
            .iter()
            .flatten()
            .copied()
            .fold(None::<Vector4<f64>>, |b, q| match b {
                Some(b) if margin(&b) >= margin(&q) => Some(b),
                _ => Some(q),
            });
        let sol = solve_at(&m, &p, 0.0, true).expect("in limits");
        assert_eq!(Some(sol), best);
        assert_eq!(solve_at(&m, &p, 0.0, true), solve_at(&m, &p, 0.0, true));
    }

    #[test]
    fn on_the_shoulder_axis_theta1_is_free() {
        let m = Model::default();
        // Straight above the shoulder: X = Y - y_b = 0.
        let p = Vector3::new(0.0, 0.2, 0.35);
        let q = solve_at(&m, &p, 0.2, true).expect("reachable straight up");
        assert_eq!(q[THETA1], 0.0);
        assert!(dist(&tool_position(&m, &q), &p) < 1e-12);
    }

    #[test]
    fn manipulability_policy_finds_the_interior_optimum() {
        let m = Model::default();
        // Low and close to the chair: the optimum y_b is interior (a stationary point).
        let p = Vector3::new(0.12, 0.3, 0.05);
        let q = solve(
            &m,
            &p,
            &IkOptions {
                limits: false,
                track: TrackPolicy::Manipulability,
            },
        )
        .expect("reachable");
        let mu = manipulability(&m, &q);
        // Interior: well inside the reachable interval (about 0.019 .. 0.581 m), not at an end.
        let free = feasible_track(&m, &p, false).expect("finite");
        assert_eq!(free.len(), 1);
        assert!(
            q[Y_B] > free[0].min + 0.01 && q[Y_B] < free[0].max - 0.01,
            "{q} in {free:?}"
        );
        for dy in [-1e-4, 1e-4] {
            if let Ok(qq) = solve_at(&m, &p, q[Y_B] + dy, false) {
                assert!(manipulability(&m, &qq) <= mu);
            }
        }
        assert!(dist(&tool_position(&m, &q), &p) < 1e-12);
    }

    #[test]
    fn normalize_angle_range() {
        assert_eq!(normalize_angle(-PI), PI);
        assert_eq!(normalize_angle(PI), PI);
        assert_eq!(normalize_angle(-0.0).to_bits(), 0.0f64.to_bits());
        assert_abs_diff_eq!(normalize_angle(3.0 * PI + 0.1), -PI + 0.1, epsilon = 1e-14);
        assert_abs_diff_eq!(normalize_angle(-7.0), -7.0 + TAU, epsilon = 1e-15);
    }

    #[test]
    fn fit_to_limits_checks_everything() {
        let m = Model::default();
        assert!(fit_to_limits(&m, &Vector4::new(0.5, 0.5, 0.5, 0.2)).is_some());
        assert!(fit_to_limits(&m, &Vector4::new(0.5, 0.5, 0.5, 0.6)).is_none());
        assert!(fit_to_limits(&m, &Vector4::new(-0.5, 0.5, 0.5, 0.2)).is_none());
        let wrapped = fit_to_limits(&m, &Vector4::new(0.5 + TAU, 0.5, 0.5, 0.2)).expect("mod 2 pi");
        assert_abs_diff_eq!(wrapped[THETA1], 0.5, epsilon = 1e-15);
    }
}
