//! The feasible track set of a target: the closed-form breakpoints of `y_b` at which a joint
//! bound or a reach radius is crossed, the scan of the pieces between them, and the bisection
//! of each interval end to [`TRACK_TOLERANCE`] (see the module docs of [`super`]).

use super::closed_form::{check_target, local, out_of_reach, select, Failure};
use super::limits::{joint_limit_error, Miss};
use super::{IkError, REACH_TOLERANCE, TRACK_TOLERANCE};
use crate::model::{Model, Range, THETA1, THETA2, THETA3, Y_B};
use nalgebra::Vector3;

/// Evenly spaced extra cut points of the track search, on top of the closed-form breakpoints.
const SAFETY_SAMPLES: usize = 32;
/// Capacity of the fixed buffers of the track search (breakpoints + samples + ends).
const MAX_POINTS: usize = 80;

/// The feasible track positions for `target`: the sorted, disjoint closed intervals of `y_b`
/// at which [`solve_at`](super::solve_at) succeeds (with `limits` on: within the track and every joint limit;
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
pub(super) fn search_domain(m: &Model, target: &Vector3<f64>, limits: bool) -> Range {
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
pub(super) struct Scan {
    ivals: [(f64, f64); MAX_POINTS],
    n: usize,
    domain: Range,
    /// The smallest joint-limit miss seen: (miss rad, y_b, error).
    nearest: Option<(f64, f64, Miss)>,
}

impl Scan {
    fn push(&mut self, lo: f64, hi: f64) {
        if self.n < MAX_POINTS {
            self.ivals[self.n] = (lo, hi);
            self.n += 1;
        }
    }

    pub(super) fn intervals(&self) -> &[(f64, f64)] {
        &self.ivals[..self.n]
    }

    /// The error when no interval was found.
    pub(super) fn failure(&self, m: &Model, target: &Vector3<f64>, limits: bool) -> IkError {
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

/// The feasible intervals over the sorted breakpoints `p` (points where feasibility may
/// change), handed to `push` in order: the atoms p0, (p0, p1), p1, ..., p_last are walked in
/// order, even atoms the points, odd atoms the open pieces between them (tested at their
/// midpoints by `eval`); an interval end inside a piece is bisected with `feasible` to
/// [`TRACK_TOLERANCE`]. The one interval walk of every track search (straight and chain).
pub(crate) fn walk(
    p: &[f64],
    mut eval: impl FnMut(f64) -> bool,
    feasible: &impl Fn(f64) -> bool,
    mut push: impl FnMut(f64, f64),
) {
    let n = p.len();
    // `start` is the low end of the interval being built.
    let mut start: Option<f64> = None;
    for k in 0..(2 * n).saturating_sub(1) {
        let i = k / 2;
        let is_point = k % 2 == 0;
        let at = if is_point {
            p[i]
        } else {
            0.5 * (p[i] + p[i + 1])
        };
        match (eval(at), start) {
            (true, None) => {
                // A point opens at itself; a piece after a failed point opens just above it.
                start = Some(if is_point {
                    at
                } else {
                    refine(p[i], at, feasible)
                });
            }
            (false, Some(lo)) => {
                // A failed point closes the piece before it just below itself; a failed piece
                // closes at the point before it.
                let hi = if is_point {
                    refine(at, 0.5 * (p[i - 1] + at), feasible)
                } else {
                    p[i]
                };
                push(lo, hi);
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(lo), Some(&hi)) = (start, p.last()) {
        push(lo, hi);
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

pub(super) fn scan(
    m: &Model,
    target: &Vector3<f64>,
    limits: bool,
    domain: &Range,
) -> Result<Scan, IkError> {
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
    walk(p, eval, &feasible, |lo, hi| s.push(lo, hi));
    s.nearest = nearest.get();
    Ok(s)
}
