//! The closed form at one track position: the shoulder-frame quantities of a target, its four
//! [`branches`], and [`solve_at`], which picks the branch within the limits.

use super::limits::{fit_arm, joint_limit_error, normalize_angle, Miss};
use super::{IkError, REACH_TOLERANCE};
use crate::model::{Model, THETA1, Y_B};
use nalgebra::{Vector3, Vector4};
use std::f64::consts::PI;

/// Shoulder-frame quantities of a target at a track position.
#[derive(Debug, Clone, Copy)]
pub(super) struct Local {
    x: f64,
    u: f64,
    w: f64,
    /// `X² + u² + w²`, squared distance from the shoulder.
    pub(super) d2: f64,
    /// eq. 7, unclamped.
    c3: f64,
}

pub(super) fn local(m: &Model, target: &Vector3<f64>, y_b: f64) -> Local {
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

pub(super) fn out_of_reach(m: &Model, l: &Local) -> IkError {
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

pub(super) fn check_target(target: &Vector3<f64>) -> Result<(), IkError> {
    for (v, field) in target.iter().zip(["target.x", "target.y", "target.z"]) {
        if !v.is_finite() {
            return Err(IkError::NonFinite { field });
        }
    }
    Ok(())
}

/// Why one track position fails.
#[derive(Debug, Clone, Copy)]
pub(super) enum Failure {
    Reach(Local),
    Limit(Miss),
}

/// Branch selection at one track position, without the track check. Inputs finite.
pub(super) fn select(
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

pub(crate) fn solve_joints(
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
