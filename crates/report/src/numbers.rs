//! The numbers behind the page, computed from the [`Report`] and written as `numbers.json`.
//!
//! Every force vector is in Theta order `[tau1, tau2, tau3, F4]` (N·m, N·m, N·m, N); "peak" is
//! the largest magnitude over the samples, "rms" the root mean square over the samples.

use serde::{Deserialize, Serialize};
use wmra_model::Vector4;

use crate::data::{Comparison, Future, PointCheck, Report, Scenario, Trace, Workspace};

/// Peaks of one force trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peaks {
    /// `max |tau_i|` over the samples.
    pub peak_abs: [f64; 4],
    /// Sim time of each peak, s.
    pub peak_time: [f64; 4],
    /// Root mean square of each component.
    pub rms: [f64; 4],
    /// `max(peak_abs[0..3])`: the largest arm torque, N·m.
    pub peak_arm: f64,
}

impl Peaks {
    /// Peaks of `trace.tau`.
    pub fn of(trace: &Trace) -> Self {
        Self::of_forces(&trace.t, &trace.tau)
    }

    /// Peaks of `tau` sampled at `t`.
    pub fn of_forces(t: &[f64], tau: &[Vector4<f64>]) -> Self {
        let mut peak_abs = [0.0; 4];
        let mut peak_time = [0.0; 4];
        let mut sq = [0.0; 4];
        for (k, f) in tau.iter().enumerate() {
            for i in 0..4 {
                let a = f[i].abs();
                if a > peak_abs[i] {
                    peak_abs[i] = a;
                    peak_time[i] = t.get(k).copied().unwrap_or(0.0);
                }
                sq[i] += f[i] * f[i];
            }
        }
        let n = tau.len().max(1) as f64;
        let rms = sq.map(|s| (s / n).sqrt());
        Self {
            peak_abs,
            peak_time,
            rms,
            peak_arm: peak_abs[0].max(peak_abs[1]).max(peak_abs[2]),
        }
    }
}

/// Fig. 4-6 as numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorkspaceNumbers {
    /// Side of the measuring cells, m.
    pub cell_m: f64,
    /// Fig. 4: theta1 = 0, base fixed, X-Z plane area, m².
    pub xz_plane_m2: f64,
    /// Fig. 5: theta1 = 0 along the track, volume, m³.
    pub along_track_m3: f64,
    /// Fig. 6: theta1 over its range, base along the track, volume, m³.
    pub full_m3: f64,
    /// The same arm on a fixed base (at the track start), volume, m³.
    pub full_fixed_base_m3: f64,
    /// `full_m3 / full_fixed_base_m3`: how much volume the track adds.
    pub volume_ratio: f64,
}

impl WorkspaceNumbers {
    /// From the maps.
    pub fn of(w: &Workspace) -> Self {
        let get = |name: &str| w.map(name).map(|m| m.measure).unwrap_or(f64::NAN);
        let full = get("full");
        let fixed = get("full_fixed_base");
        Self {
            cell_m: w.settings.cell,
            xz_plane_m2: get("xz_plane"),
            along_track_m3: get("along_track"),
            full_m3: full,
            full_fixed_base_m3: fixed,
            volume_ratio: if fixed > 0.0 { full / fixed } else { f64::NAN },
        }
    }
}

/// Eq. 35-36 against the limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckNumbers {
    /// `Pos1` or `Pos2`.
    pub name: String,
    /// The point, m.
    pub target: [f64; 3],
    /// Reachable within every limit from some track position.
    pub reachable_in_limits: bool,
    /// `[min, max]` of each feasible track interval within the limits, m.
    pub feasible_track_in_limits: Vec<[f64; 2]>,
    /// The same with the limits off (track unbounded), m.
    pub feasible_track_no_limits: Vec<[f64; 2]>,
    /// The limits-off IK pose (rad, m), if reachable.
    pub no_limits_q: Option<[f64; 4]>,
}

impl CheckNumbers {
    /// From a check.
    pub fn of(c: &PointCheck) -> Self {
        Self {
            name: c.name.clone(),
            target: c.target.into(),
            reachable_in_limits: !c.feasible_in_limits.is_empty(),
            feasible_track_in_limits: c
                .feasible_in_limits
                .iter()
                .map(|r| [r.min, r.max])
                .collect(),
            feasible_track_no_limits: c
                .feasible_no_limits
                .iter()
                .map(|r| [r.min, r.max])
                .collect(),
            no_limits_q: c.no_limits.map(Into::into),
        }
    }
}

/// A co-simulation run as numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimNumbers {
    /// Peaks of the torque the dynamics service commanded, over every recorded step.
    pub commanded: Peaks,
    /// The plant finished at rest at the goal.
    pub success: bool,
    /// Final tool error, m.
    pub final_tool_error_m: f64,
    /// Plant steps.
    pub steps: u64,
    /// Largest tool distance from the planned path at the same sim time, m (over the plan).
    pub max_tracking_error_m: f64,
}

/// One motion as numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunNumbers {
    /// Scenario key.
    pub key: String,
    /// Limits on.
    pub limits: bool,
    /// Motion duration, s.
    pub duration_s: f64,
    /// Start pose.
    pub start_q: [f64; 4],
    /// End pose.
    pub target_q: [f64; 4],
    /// Inverse dynamics along the plan.
    pub planned: Peaks,
    /// The co-simulation.
    pub simulated: Option<SimNumbers>,
}

impl RunNumbers {
    /// From a scenario.
    pub fn of(s: &Scenario) -> Self {
        Self {
            key: s.key.clone(),
            limits: s.limits,
            duration_s: s.duration,
            start_q: s.start_q.into(),
            target_q: s.target_q.into(),
            planned: Peaks::of(&s.planned),
            simulated: s.simulated.as_ref().map(|sim| SimNumbers {
                commanded: Peaks::of(&sim.trace),
                success: sim.success,
                final_tool_error_m: sim.final_tool_error,
                steps: sim.steps,
                max_tracking_error_m: tracking_error(&s.planned, &sim.trace),
            }),
        }
    }
}

/// Largest tool distance between `sim` and `plan` at the plan's sample times (`sim` is
/// linearly interpolated; times outside `sim` are skipped).
pub fn tracking_error(plan: &Trace, sim: &Trace) -> f64 {
    let mut worst: f64 = 0.0;
    let mut j = 0;
    for (k, &t) in plan.t.iter().enumerate() {
        while j + 1 < sim.t.len() && sim.t[j + 1] < t {
            j += 1;
        }
        if j + 1 >= sim.t.len() || sim.t[j] > t {
            continue;
        }
        let (t0, t1) = (sim.t[j], sim.t[j + 1]);
        let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        let p = sim.tool[j] + (sim.tool[j + 1] - sim.tool[j]) * s.clamp(0.0, 1.0);
        worst = worst.max((p - plan.tool[k]).norm());
    }
    worst
}

/// The arm-torque comparison as numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparisonNumbers {
    /// Tool start, m.
    pub from: [f64; 3],
    /// Tool goal, m.
    pub to: [f64; 3],
    /// Motion duration, s.
    pub duration_s: f64,
    /// Carriage travel of the track variant, m.
    pub track_travel_m: f64,
    /// Fixed base.
    pub fixed: Peaks,
    /// Track moving.
    pub track: Peaks,
    /// Track variant's arm motion, carriage held still.
    pub carriage_still: Peaks,
    /// `track.peak_abs[i] / fixed.peak_abs[i]` for the three arm joints.
    pub peak_ratio_track_to_fixed: [f64; 3],
    /// `track.peak_arm / fixed.peak_arm`.
    pub peak_arm_ratio: f64,
    /// `max |track - carriage_still|` per coordinate: what the carriage's motion adds to each
    /// arm torque (and the carriage force), N·m / N.
    pub carriage_motion_peak: [f64; 4],
    /// `carriage_motion_peak[0..3]` max over `track.peak_arm`: the carriage's share of the
    /// largest arm torque.
    pub carriage_motion_share: f64,
}

impl ComparisonNumbers {
    /// From a comparison.
    pub fn of(c: &Comparison) -> Self {
        let fixed = Peaks::of(&c.fixed);
        let track = Peaks::of(&c.track);
        let still = Peaks::of(&c.carriage_still);
        let mut extra = [0.0_f64; 4];
        for (a, b) in c.track.tau.iter().zip(&c.carriage_still.tau) {
            for i in 0..4 {
                extra[i] = extra[i].max((a[i] - b[i]).abs());
            }
        }
        let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
        let travel = match (c.track.q.first(), c.track.q.last()) {
            (Some(a), Some(b)) => (b[3] - a[3]).abs(),
            _ => 0.0,
        };
        Self {
            from: c.from.into(),
            to: c.to.into(),
            duration_s: c.duration,
            track_travel_m: travel,
            fixed,
            track,
            carriage_still: still,
            peak_ratio_track_to_fixed: std::array::from_fn(|i| {
                ratio(track.peak_abs[i], fixed.peak_abs[i])
            }),
            peak_arm_ratio: ratio(track.peak_arm, fixed.peak_arm),
            carriage_motion_peak: extra,
            carriage_motion_share: ratio(extra[0].max(extra[1]).max(extra[2]), track.peak_arm),
        }
    }
}

/// Everything in `numbers.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Numbers {
    /// Fig. 4-6.
    pub workspace: WorkspaceNumbers,
    /// Eq. 35-36.
    pub checks: Vec<CheckNumbers>,
    /// Fig. 7-12, one per scenario.
    pub runs: Vec<RunNumbers>,
    /// The arm-torque comparison.
    pub comparison: Option<ComparisonNumbers>,
    /// The paper's future work (Fig. 13, the rail).
    #[serde(default)]
    pub future: Option<FutureNumbers>,
}

/// One row of the chain's workspace table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachNumbers {
    /// Row key.
    pub key: String,
    /// Reachable volume, m³.
    pub volume_m3: f64,
    /// `volume_m3` over the fixed base's (the first row's).
    pub ratio_to_fixed: f64,
    /// Lowest and highest reachable cube centre, m.
    pub z_range: [f64; 2],
    /// Reachable floor area, m².
    pub floor_area_m2: f64,
    /// The mouth is reached within every limit.
    pub reaches_mouth: bool,
    /// From where: `[s, z_b]`, m.
    pub mouth_from: Option<[f64; 2]>,
}

/// The paper's future work as numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FutureNumbers {
    /// Side of the cubes, m.
    pub cell_m: f64,
    /// The track's length, m.
    pub track_length_m: f64,
    /// The table.
    pub rows: Vec<ReachNumbers>,
    /// Final tool error of the run round the corner, m.
    pub corner_final_error_m: Option<f64>,
    /// Arc length at its start and end, m.
    pub corner_s: Option<[f64; 2]>,
}

impl FutureNumbers {
    /// From the section's data.
    pub fn of(f: &Future) -> Self {
        let fixed = f.rows.first().map_or(f64::NAN, |r| r.volume_m3);
        Self {
            cell_m: f.cell,
            track_length_m: f.track_length,
            rows: f
                .rows
                .iter()
                .map(|r| ReachNumbers {
                    key: r.key.clone(),
                    volume_m3: r.volume_m3,
                    ratio_to_fixed: r.volume_m3 / fixed,
                    z_range: r.z_range,
                    floor_area_m2: r.floor_area_m2,
                    reaches_mouth: r.mouth.is_ok(),
                    mouth_from: r.mouth.as_ref().ok().map(|&(s, z)| [s, z]),
                })
                .collect(),
            corner_final_error_m: f.corner.as_ref().map(|c| c.final_error_m),
            corner_s: f.corner.as_ref().map(|c| c.s),
        }
    }
}

impl Numbers {
    /// Compute every number of the report.
    pub fn of(r: &Report) -> Self {
        Self {
            workspace: WorkspaceNumbers::of(&r.workspace),
            checks: r.checks.iter().map(CheckNumbers::of).collect(),
            runs: r.scenarios.iter().map(RunNumbers::of).collect(),
            comparison: r.comparison.as_ref().map(ComparisonNumbers::of),
            future: r.future.as_ref().map(FutureNumbers::of),
        }
    }

    /// The run with this key.
    pub fn run(&self, key: &str) -> Option<&RunNumbers> {
        self.runs.iter().find(|r| r.key == key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use wmra_model::Vector3;

    fn trace(tau: &[[f64; 4]]) -> Trace {
        let n = tau.len();
        Trace {
            t: (0..n).map(|k| k as f64 * 0.1).collect(),
            q: vec![Vector4::zeros(); n],
            tau: tau.iter().map(|f| Vector4::from(*f)).collect(),
            tool: vec![Vector3::zeros(); n],
        }
    }

    #[test]
    fn peaks_take_magnitudes_and_times() {
        let p = Peaks::of(&trace(&[[1.0, -3.0, 0.5, 2.0], [-2.0, 1.0, 0.25, -4.0]]));
        assert_eq!(p.peak_abs, [2.0, 3.0, 0.5, 4.0]);
        assert_relative_eq!(p.peak_time[0], 0.1);
        assert_relative_eq!(p.peak_time[1], 0.0);
        assert_relative_eq!(p.peak_arm, 3.0);
        assert_relative_eq!(p.rms[0], (2.5_f64).sqrt());
    }

    #[test]
    fn tracking_error_interpolates() {
        let mut plan = trace(&[[0.0; 4]; 3]);
        plan.t = vec![0.0, 0.05, 0.1];
        plan.tool = vec![
            Vector3::zeros(),
            Vector3::new(0.5, 0.0, 0.0),
            Vector3::zeros(),
        ];
        let mut sim = trace(&[[0.0; 4]; 2]);
        sim.tool = vec![Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0)];
        // At t = 0.05 the simulation is at 0.5 (interpolated): no error there; at t = 0.1 it is
        // at 1.0 against the plan's 0.
        assert_relative_eq!(tracking_error(&plan, &sim), 1.0);
    }
}
