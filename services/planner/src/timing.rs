//! Torque-limited time scaling: the shortest duration for which the inverse dynamics along the
//! path stays within per-coordinate effort bounds (and the velocity limits), found by
//! bisection on a common scale of the segment durations. Pure: a function of the model, the
//! path's points and shape, and the bounds.

use wmra_model::dynamics::inverse_dynamics;
use wmra_model::trajectory::Trajectory;
use wmra_model::{Model, Vector4, NDOF};

/// Samples per segment of the effort check (plus both ends).
pub const EFFORT_SAMPLES: usize = 128;

/// Bisection steps (the scale is found to 2^-40 of its bracket).
const BISECTIONS: usize = 40;

/// Largest scale tried before the path is declared infeasible (gravity alone too much).
const MAX_SCALE: f64 = 1e4;

/// Peak |inverse-dynamics effort| / `bound` per coordinate along `tr`, sampled.
pub fn peak_effort_ratio(model: &Model, tr: &Trajectory, bound: &[f64; NDOF]) -> [f64; NDOF] {
    let mut peak = [0.0_f64; NDOF];
    for seg in &tr.segments {
        for i in 0..=EFFORT_SAMPLES {
            let s = seg.sample_local(seg.duration * i as f64 / EFFORT_SAMPLES as f64);
            let tau = inverse_dynamics(model, &s.q, &s.qd, &s.qdd);
            for j in 0..NDOF {
                peak[j] = peak[j].max(tau[j].abs() / bound[j]);
            }
        }
    }
    peak
}

/// Why no scale works.
#[derive(Debug, Clone, PartialEq)]
pub struct Infeasible {
    /// The coordinate whose bound is exceeded even at the slowest scale tried.
    pub joint: usize,
    /// Its effort ratio there.
    pub ratio: f64,
    /// The durations' total at that scale, s.
    pub duration: f64,
}

/// The smallest scale `λ >= 1` of `base` (the shortest durations within the velocity limits)
/// for which `build(base · λ)` keeps every effort ratio within 1 and every speed within
/// `vmax`; with the trajectory at that scale.
pub fn scale_to_effort(
    model: &Model,
    base: &[f64],
    bound: &[f64; NDOF],
    vmax: &[f64; NDOF],
    build: impl Fn(&[f64]) -> Option<Trajectory>,
) -> Result<(f64, Trajectory), Infeasible> {
    let at = |scale: f64| -> Option<(Trajectory, [f64; NDOF], bool)> {
        let d: Vec<f64> = base.iter().map(|b| b * scale).collect();
        let tr = build(&d)?;
        let ratio = peak_effort_ratio(model, &tr, bound);
        let speed = crate::plan::peak_speed(&tr);
        let ok = ratio.iter().all(|r| *r <= 1.0)
            && (0..NDOF).all(|j| speed[j] <= vmax[j] * (1.0 + 1e-9));
        Some((tr, ratio, ok))
    };
    let infeasible = |scale: f64, ratio: [f64; NDOF]| {
        let (joint, r) =
            ratio
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (j, r)| if r > a.1 { (j, r) } else { a },
                );
        Infeasible {
            joint,
            ratio: r,
            duration: base.iter().sum::<f64>() * scale,
        }
    };
    let mut hi = 1.0;
    let mut best = loop {
        match at(hi) {
            Some((tr, _, true)) => break tr,
            Some((_, ratio, false)) if hi >= MAX_SCALE => return Err(infeasible(hi, ratio)),
            None if hi >= MAX_SCALE => return Err(infeasible(hi, [f64::INFINITY; NDOF])),
            _ => hi *= 2.0,
        }
    };
    if hi == 1.0 {
        return Ok((1.0, best));
    }
    let mut lo = hi / 2.0;
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        match at(mid) {
            Some((tr, _, true)) => {
                hi = mid;
                best = tr;
            }
            _ => lo = mid,
        }
    }
    Ok((hi, best))
}

/// `v` with each entry scaled by `f`.
pub fn scaled(v: &[f64; NDOF], f: f64) -> [f64; NDOF] {
    let mut out = *v;
    for x in &mut out {
        *x *= f;
    }
    out
}

/// The effort ratio vector as a plain list (for `PlanInfo`).
pub fn as_list(r: &[f64; NDOF]) -> Vec<f64> {
    Vector4::from(*r).iter().copied().collect()
}
