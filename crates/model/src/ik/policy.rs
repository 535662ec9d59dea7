//! [`solve`]: the track position chosen by the [`TrackPolicy`], then the closed form there.

use super::closed_form::{check_target, solve_at, solve_joints};
use super::track::{scan, search_domain};
use super::{IkError, IkOptions, TrackPolicy};
use crate::kinematics::manipulability;
use crate::model::{Model, Y_B};
use nalgebra::{Vector3, Vector4};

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

/// Candidate maximisers of the manipulability over the feasible interval `[lo, hi]`: its ends,
/// `u = 0`, and the stationary points of `t (1 - c3(t)²)`, `t = X² + u²` (see
/// [`TrackPolicy::Manipulability`]).
pub(crate) fn manipulability_candidates(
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
