//! Torque-limited time scaling: the shortest duration for which the inverse dynamics along the
//! path stays within per-coordinate effort bounds (and the velocity limits), found by
//! bisection on a common scale of the segment durations. Pure: a function of the model's
//! chain (its inverse dynamics, [`wmra_model::chain::dynamics::inverse_dynamics`]), the path's
//! points and shape, and the bounds. Bounds and ratios are per coordinate, `chain.dof()` of
//! them (4, or 5 with the rail).

use wmra_model::chain::dynamics::inverse_dynamics;
use wmra_model::chain::Chain;
use wmra_model::trajectory::Trajectory;

/// Samples per segment of the effort check (plus both ends).
pub const EFFORT_SAMPLES: usize = 128;

/// Bisection steps (the scale is found to 2^-40 of its bracket).
const BISECTIONS: usize = 40;

/// Largest scale tried before the path is declared infeasible (gravity alone too much).
const MAX_SCALE: f64 = 1e4;

/// Peak |inverse-dynamics effort| / `bound` per coordinate along `tr`, sampled: one entry per
/// coordinate of the chain (`chain.dof()`; `bound` holds at least that many, e.g. the chain's
/// `effort_limits()`).
pub fn peak_effort_ratio(chain: &Chain, tr: &Trajectory, bound: &[f64]) -> Vec<f64> {
    let dof = chain.dof();
    let mut peak = vec![0.0_f64; dof];
    for seg in &tr.segments {
        for i in 0..=EFFORT_SAMPLES {
            let s = seg.sample_local(seg.duration * i as f64 / EFFORT_SAMPLES as f64);
            let tau = inverse_dynamics(chain, &s.q, &s.qd, &s.qdd);
            for j in 0..dof {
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
/// `vmax`; with the trajectory at that scale. `bound` and `vmax` hold at least `chain.dof()`
/// entries.
pub fn scale_to_effort(
    chain: &Chain,
    base: &[f64],
    bound: &[f64],
    vmax: &[f64],
    build: impl Fn(&[f64]) -> Option<Trajectory>,
) -> Result<(f64, Trajectory), Infeasible> {
    let dof = chain.dof();
    let at = |scale: f64| -> Option<(Trajectory, Vec<f64>, bool)> {
        let d: Vec<f64> = base.iter().map(|b| b * scale).collect();
        let tr = build(&d)?;
        let ratio = peak_effort_ratio(chain, &tr, bound);
        let speed = crate::sample::peak_speed(&tr);
        let ok =
            ratio.iter().all(|r| *r <= 1.0) && (0..dof).all(|j| speed[j] <= vmax[j] * (1.0 + 1e-9));
        Some((tr, ratio, ok))
    };
    let infeasible = |scale: f64, ratio: Vec<f64>| {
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
            None if hi >= MAX_SCALE => return Err(infeasible(hi, vec![f64::INFINITY; dof])),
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
pub fn scaled<const N: usize>(v: &[f64; N], f: f64) -> [f64; N] {
    let mut out = *v;
    for x in &mut out {
        *x *= f;
    }
    out
}

/// The effort ratio vector as a plain list (for `PlanInfo`): its `dof` entries.
pub fn as_list(r: &[f64]) -> Vec<f64> {
    r.to_vec()
}
