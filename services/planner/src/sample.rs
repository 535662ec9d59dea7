//! Sampling a planned trajectory: the check times of each segment, and the sampled peak speed
//! and position excursion the planner's checks and its effort timing read.

use wmra_model::trajectory::{Trajectory, SLOTS};

/// Samples per segment of the peak-speed and position checks (plus both ends).
pub const CHECK_SAMPLES: usize = 128;

/// Local times at which a segment of length `d` is checked.
fn check_times(d: f64) -> impl Iterator<Item = f64> {
    (0..=CHECK_SAMPLES).map(move |i| d * i as f64 / CHECK_SAMPLES as f64)
}

/// Sampled peak speed of every slot of the trajectory (slot 4 is 0 at 4 DOF).
pub fn peak_speed(tr: &Trajectory) -> [f64; SLOTS] {
    let mut peak = [0.0_f64; SLOTS];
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

/// Sampled lowest and highest position of the first `dof` coordinates.
pub(crate) fn excursion(tr: &Trajectory, dof: usize) -> ([f64; SLOTS], [f64; SLOTS]) {
    let mut lo = [f64::INFINITY; SLOTS];
    let mut hi = [f64::NEG_INFINITY; SLOTS];
    for seg in &tr.segments {
        for tau in check_times(seg.duration) {
            let s = seg.sample_local(tau);
            for j in 0..dof {
                lo[j] = lo[j].min(s.q[j]);
                hi[j] = hi[j].max(s.q[j]);
            }
        }
    }
    (lo, hi)
}
