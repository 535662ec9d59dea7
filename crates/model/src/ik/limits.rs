//! Angles modulo a turn against the joint limits: the representative of an angle inside its
//! range, snapping onto a bound within [`ANGLE_TOLERANCE`], and the worst joint of a branch
//! that misses.

use super::{IkError, ANGLE_TOLERANCE};
use crate::model::{Model, Range, JOINT_NAMES, THETA1, THETA2, THETA3, Y_B};
use nalgebra::Vector4;
use std::f64::consts::{PI, TAU};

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
pub(super) struct Miss {
    pub(super) joint: usize,
    pub(super) value: f64,
    pub(super) miss: f64,
}

/// Fit the three angles of `q` into the model's limits. Ok: the fitted `q` and its smallest
/// margin; Err: the worst joint.
pub(super) fn fit_arm(m: &Model, q: &Vector4<f64>) -> Result<(Vector4<f64>, f64), Miss> {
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

pub(super) fn joint_limit_error(m: &Model, miss: &Miss) -> IkError {
    let r = m.limits().position[miss.joint];
    IkError::JointLimit {
        joint: JOINT_NAMES[miss.joint],
        value: miss.value,
        min: r.min,
        max: r.max,
    }
}
