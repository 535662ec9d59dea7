//! The paper's workspace figures (Fig. 4-6) as point sets with their area or volume, and the
//! same for a fixed base, so the paper's "much wider workspace" claim becomes a number.
//!
//! Each [`WorkspaceMap`] has two parts:
//!
//! - **points**, sampled from joint space like the paper's figures: a regular grid over the
//!   joint ranges (`joint_samples` values per angle, `track_samples` positions of `y_b`, both
//!   ends included), mapped through [`tool_position`];
//! - a **measure** by grid membership: space is cut into cubes (squares for the plane) of side
//!   `cell` aligned with frame 0, and a cell counts when its centre is reachable within every
//!   limit according to the inverse kinematics ([`crate::ik`]). The measure converges to the
//!   exact area/volume as the cell shrinks (boundary error O(cell)); the tests compare it
//!   with closed-form values.
//!
//! Maps, in order:
//!
//! 1. `xz_plane` (Fig. 4): theta1 = 0, base fixed at the track start; the X-Z plane; area.
//! 2. `along_track` (Fig. 5): theta1 = 0, base anywhere on the track; volume (a slab: the
//!    plane's area times the track length, which the tests check).
//! 3. `full` (Fig. 6): theta1 over its range, base anywhere on the track; volume.
//! 4. `full_fixed_base`: theta1 over its range, base fixed at the track start; volume (the
//!    conventional fixed-mount arm the paper compares against).
//!
//! For the two track-swept volumes the IK question "is there a `y_b` on the track that reaches
//! the centre?" is answered per vertical column `(X, Z)`: [`crate::ik`]'s exact interval search
//! gives every base offset `v` from which `(X, 0, Z)` is reachable, and the cell at height `Y`
//! is reachable from the track iff `Y + v` meets the track for some such `v` (fixed base:
//! iff `y_b0 - Y` is one of them). Everything is deterministic (no random numbers).
//!
//! A model without finite limits (e.g. [`Model::without_limits`]) has no bounded workspace:
//! infinite angle ranges are sampled over one turn `[-pi, pi]` and an infinite track is taken
//! as the single position `y_b = 0`.

use crate::ik::{self, branches, fit_to_limits};
use crate::kinematics::tool_position;
use crate::model::{Model, Range, THETA1, THETA2, THETA3, Y_B};
use nalgebra::{Vector3, Vector4};
use std::fmt::Write as _;

/// One workspace map: sampled points and the measured area or volume.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkspaceMap {
    /// `xz_plane`, `along_track`, `full` or `full_fixed_base`.
    pub name: &'static str,
    /// What was swept and how it was measured, in words.
    pub description: String,
    /// Tool positions in frame 0 (m) over a joint-space grid.
    pub points: Vec<Vector3<f64>>,
    /// Area (m²) or volume (m³) by grid membership.
    pub measure: f64,
    /// `"m^2"` or `"m^3"`.
    pub unit: &'static str,
}

/// Resolution of [`maps`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkspaceSettings {
    /// Grid values per joint angle for the point sets (ends included; >= 1).
    pub joint_samples: usize,
    /// Side of the measuring cells, m (> 0).
    pub cell: f64,
    /// Track positions for the point sets (ends included; >= 1).
    pub track_samples: usize,
}

impl Default for WorkspaceSettings {
    /// 25 samples per angle, 10 track positions, 5 mm cells: about 0.3 s in an optimised
    /// build, measures within about 1 % of the converged values.
    fn default() -> Self {
        Self {
            joint_samples: 25,
            cell: 0.005,
            track_samples: 10,
        }
    }
}

/// `n` evenly spaced values over `r`, ends included (the middle for `n = 1`).
fn linspace(r: &Range, n: usize) -> impl Iterator<Item = f64> + '_ {
    let n = n.max(1);
    (0..n).map(move |i| {
        if n == 1 {
            r.mid()
        } else {
            r.min + r.span() * i as f64 / (n - 1) as f64
        }
    })
}

/// Cell centres along one axis covering `[lo, hi]`, cell boundaries on multiples of `h`.
#[derive(Debug, Clone, Copy)]
struct Axis {
    start: f64,
    n: usize,
    h: f64,
}

impl Axis {
    fn covering(lo: f64, hi: f64, h: f64) -> Self {
        let a = (lo / h).floor();
        let b = (hi / h).ceil();
        Self {
            start: a * h,
            n: (b - a).max(1.0) as usize,
            h,
        }
    }
    fn centre(&self, i: usize) -> f64 {
        self.start + (i as f64 + 0.5) * self.h
    }
    fn centres(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.n).map(|i| self.centre(i))
    }
}

/// The sampling ranges: the model's limits, made finite.
#[derive(Debug, Clone, Copy)]
struct Ranges {
    theta1: Range,
    theta2: Range,
    theta3: Range,
    track: Range,
}

fn finite_or(r: Range, fallback: Range) -> Range {
    if r.min.is_finite() && r.max.is_finite() {
        r
    } else {
        fallback
    }
}

fn ranges(m: &Model) -> Ranges {
    let lim = &m.limits().position;
    let turn = Range::new(-std::f64::consts::PI, std::f64::consts::PI);
    Ranges {
        theta1: finite_or(lim[THETA1], turn),
        theta2: finite_or(lim[THETA2], turn),
        theta3: finite_or(lim[THETA3], turn),
        track: finite_or(lim[Y_B], Range::new(0.0, 0.0)),
    }
}

/// Whether the arm reaches `(x, y_b, z)` with theta1 = 0 from base position `y_b`, every
/// joint within limits (the planar membership of Fig. 4 and 5).
fn planar_member(m: &Model, x: f64, y_b: f64, z: f64) -> bool {
    let target = Vector3::new(x, y_b, z);
    branches(m, &target, y_b)
        .iter()
        .flatten()
        .any(|q| q[THETA1] == 0.0 && fit_to_limits(m, q).is_some())
}

/// Per vertical column `(x, z)`: every base offset from which `(x, 0, z)` is reachable
/// within the joint limits.
fn column_offsets(m: &Model, x: f64, z: f64, out: &mut Vec<Range>) {
    out.clear();
    let g = m.geometry();
    let reach = (g.a2 + g.a3) * (1.0 + 1e-9) + 1e-12;
    let w = z - g.d1;
    if x * x + w * w > reach * reach {
        return;
    }
    ik::feasible_offsets(
        m,
        &Vector3::new(x, 0.0, z),
        true,
        &Range::new(-reach, reach),
        out,
    );
}

/// Cell counts of the two theta1-swept maps: `(full, full_fixed_base)`.
fn count_swept(m: &Model, r: &Ranges, cell: f64) -> (usize, usize) {
    let g = m.geometry();
    let reach = g.a2 + g.a3;
    let y0 = r.track.min;
    let ax = Axis::covering(-reach, reach, cell);
    let az = Axis::covering(g.d1 - reach, g.d1 + reach, cell);
    let ay_full = Axis::covering(r.track.min - reach, r.track.max + reach, cell);
    let mut offsets = Vec::new();
    let (mut full, mut fixed) = (0usize, 0usize);
    for x in ax.centres() {
        for z in az.centres() {
            column_offsets(m, x, z, &mut offsets);
            if offsets.is_empty() {
                continue;
            }
            for y in ay_full.centres() {
                // Base y_b reaches (x, y, z) iff y_b - y is a feasible offset.
                if offsets
                    .iter()
                    .any(|o| y + o.min <= r.track.max && y + o.max >= r.track.min)
                {
                    full += 1;
                    if offsets.iter().any(|o| o.contains(y0 - y, 0.0)) {
                        fixed += 1;
                    }
                }
            }
        }
    }
    (full, fixed)
}

/// Square count of the theta1 = 0 plane at the fixed base (Fig. 4).
fn count_plane(m: &Model, r: &Ranges, cell: f64) -> usize {
    let g = m.geometry();
    let reach = g.a2 + g.a3;
    let ax = Axis::covering(-reach, reach, cell);
    let az = Axis::covering(g.d1 - reach, g.d1 + reach, cell);
    let mut plane = 0usize;
    for x in ax.centres() {
        for z in az.centres() {
            if planar_member(m, x, r.track.min, z) {
                plane += 1;
            }
        }
    }
    plane
}

/// Cube count of the theta1 = 0 slab along the track (Fig. 5): each cell is tested on its own
/// (the base must sit at the cell's own `Y` for theta1 = 0).
fn count_slab(m: &Model, r: &Ranges, cell: f64) -> usize {
    let g = m.geometry();
    let reach = g.a2 + g.a3;
    let ax = Axis::covering(-reach, reach, cell);
    let az = Axis::covering(g.d1 - reach, g.d1 + reach, cell);
    let ay = Axis::covering(r.track.min, r.track.max, cell);
    let mut slab = 0usize;
    for x in ax.centres() {
        for z in az.centres() {
            for y in ay.centres() {
                if r.track.contains(y, 0.0) && planar_member(m, x, y, z) {
                    slab += 1;
                }
            }
        }
    }
    slab
}

/// The four maps of the module docs, in order `xz_plane`, `along_track`, `full`,
/// `full_fixed_base`.
pub fn maps(m: &Model, s: &WorkspaceSettings) -> Vec<WorkspaceMap> {
    let r = ranges(m);
    let cell = s.cell;
    let y0 = r.track.min;
    let n = s.joint_samples.max(1);
    // theta1 = 0 must itself be allowed for the planar maps.
    let zero_ok = fit_to_limits(m, &Vector4::new(0.0, r.theta2.mid(), r.theta3.mid(), y0))
        .is_some()
        || fit_to_limits(m, &Vector4::new(0.0, r.theta2.min, r.theta3.min, y0)).is_some();
    let fk = |t1: f64, t2: f64, t3: f64, yb: f64| tool_position(m, &Vector4::new(t1, t2, t3, yb));

    let mut plane_pts = Vec::with_capacity(n * n);
    let mut slab_pts = Vec::with_capacity(n * n * s.track_samples);
    let mut full_pts = Vec::with_capacity(n * n * n * s.track_samples);
    let mut fixed_pts = Vec::with_capacity(n * n * n);
    for t2 in linspace(&r.theta2, n) {
        for t3 in linspace(&r.theta3, n) {
            if zero_ok {
                plane_pts.push(fk(0.0, t2, t3, y0));
                for yb in linspace(&r.track, s.track_samples) {
                    slab_pts.push(fk(0.0, t2, t3, yb));
                }
            }
            for t1 in linspace(&r.theta1, n) {
                fixed_pts.push(fk(t1, t2, t3, y0));
                for yb in linspace(&r.track, s.track_samples) {
                    full_pts.push(fk(t1, t2, t3, yb));
                }
            }
        }
    }

    let valid_cell = cell.is_finite() && cell > 0.0;
    let (plane, slab) = if valid_cell && zero_ok {
        (count_plane(m, &r, cell), count_slab(m, &r, cell))
    } else {
        (0, 0)
    };
    let (full, fixed) = if valid_cell {
        count_swept(m, &r, cell)
    } else {
        (0, 0)
    };
    let area = cell * cell;
    let vol = area * cell;
    let mm = cell * 1e3;
    let deg = |x: f64| x.to_degrees();
    vec![
        WorkspaceMap {
            name: "xz_plane",
            description: format!(
                "theta1 = 0, base fixed at y_b = {y0:.3} m: the X-Z plane (paper Fig. 4); area of \
                 the in-limit reachable set, {mm:.1} mm squares"
            ),
            points: plane_pts,
            measure: plane as f64 * area,
            unit: "m^2",
        },
        WorkspaceMap {
            name: "along_track",
            description: format!(
                "theta1 = 0, base along the track y_b in [{:.3}, {:.3}] m (paper Fig. 5); volume, \
                 {mm:.1} mm cubes",
                r.track.min, r.track.max
            ),
            points: slab_pts,
            measure: slab as f64 * vol,
            unit: "m^3",
        },
        WorkspaceMap {
            name: "full",
            description: format!(
                "theta1 in [{:.0}, {:.0}] deg, base along the track y_b in [{:.3}, {:.3}] m \
                 (paper Fig. 6); volume, {mm:.1} mm cubes",
                deg(r.theta1.min),
                deg(r.theta1.max),
                r.track.min,
                r.track.max
            ),
            points: full_pts,
            measure: full as f64 * vol,
            unit: "m^3",
        },
        WorkspaceMap {
            name: "full_fixed_base",
            description: format!(
                "theta1 in [{:.0}, {:.0}] deg, base fixed at y_b = {y0:.3} m (a conventional \
                 fixed mount); volume, {mm:.1} mm cubes",
                deg(r.theta1.min),
                deg(r.theta1.max)
            ),
            points: fixed_pts,
            measure: fixed as f64 * vol,
            unit: "m^3",
        },
    ]
}

/// A plain-text table of the maps' measures, followed by the ratio `full / full_fixed_base`
/// (how much volume the track adds) when both maps are present.
pub fn table(maps: &[WorkspaceMap]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<16} {:>12} {:<5} {:>8}  description",
        "map", "measure", "unit", "points"
    );
    for map in maps {
        let _ = writeln!(
            out,
            "{:<16} {:>12.6} {:<5} {:>8}  {}",
            map.name,
            map.measure,
            map.unit,
            map.points.len(),
            map.description
        );
    }
    let find = |name: &str| maps.iter().find(|m| m.name == name).map(|m| m.measure);
    if let (Some(full), Some(fixed)) = (find("full"), find("full_fixed_base")) {
        if fixed > 0.0 {
            let _ = writeln!(
                out,
                "full / full_fixed_base = {:.2}: the track multiplies the reachable volume by {:.2}",
                full / fixed,
                full / fixed
            );
        } else {
            let _ = writeln!(
                out,
                "full / full_fixed_base: undefined (the fixed-base volume is 0)"
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn settings(cell: f64) -> WorkspaceSettings {
        WorkspaceSettings {
            joint_samples: 9,
            cell,
            track_samples: 4,
        }
    }

    /// Exact area of the planar workspace: the map (theta2, theta3) -> (r, w) has Jacobian
    /// determinant a2 a3 sin(theta3) > 0 on Table 2's ranges, so it is injective and the
    /// area is a2 a3 (theta2 span) (cos theta3_min - cos theta3_max).
    fn exact_area(m: &Model) -> f64 {
        let g = m.geometry();
        let l = &m.limits().position;
        g.a2 * g.a3 * l[THETA2].span() * (l[THETA3].min.cos() - l[THETA3].max.cos())
    }

    /// Exact fixed-base volume by Pappus: a half turn of theta1 sweeps each planar point
    /// (r, w) over a half circle of length pi |r| (r > 0 and r < 0 land in opposite half
    /// spaces), so V = pi * integral of |r| a2 a3 sin(theta3) dtheta2 dtheta3.
    fn exact_fixed_volume(m: &Model) -> f64 {
        let g = m.geometry();
        let l = &m.limits().position;
        let n = 1500;
        let (h2, h3) = (l[THETA2].span() / n as f64, l[THETA3].span() / n as f64);
        let mut sum = 0.0;
        for i in 0..n {
            let t2 = l[THETA2].min + (i as f64 + 0.5) * h2;
            for j in 0..n {
                let t3 = l[THETA3].min + (j as f64 + 0.5) * h3;
                let r = g.a2 * t2.cos() + g.a3 * (t2 + t3).cos();
                sum += r.abs() * t3.sin();
            }
        }
        PI * g.a2 * g.a3 * sum * h2 * h3
    }

    #[test]
    fn maps_come_in_order_with_units() {
        let m = Model::default();
        let maps = maps(&m, &settings(0.01));
        let names: Vec<_> = maps.iter().map(|m| (m.name, m.unit)).collect();
        assert_eq!(
            names,
            [
                ("xz_plane", "m^2"),
                ("along_track", "m^3"),
                ("full", "m^3"),
                ("full_fixed_base", "m^3")
            ]
        );
        assert_eq!(maps[0].points.len(), 81);
        assert_eq!(maps[1].points.len(), 81 * 4);
        assert_eq!(maps[2].points.len(), 729 * 4);
        assert_eq!(maps[3].points.len(), 729);
        // The planar points lie in the plane y = y_b0, at theta1 = 0.
        assert!(maps[0].points.iter().all(|p| p.y.abs() < 1e-15));
        // Every sampled point is inside the region that was measured: reachable within limits.
        for p in maps[2].points.iter().step_by(7) {
            assert!(
                !ik::feasible_track(&m, p, true).expect("finite").is_empty(),
                "{p}"
            );
        }
    }

    #[test]
    fn plane_area_converges_to_the_exact_area() {
        let m = Model::default();
        let exact = exact_area(&m);
        // 0.15 * 0.16 * pi/2 * (cos 10 deg + 0.5) = 0.05598 m^2.
        assert_relative_eq!(
            exact,
            0.024 * FRAC_PI_2 * (10f64.to_radians().cos() + 0.5),
            max_relative = 1e-15
        );
        let r = ranges(&m);
        let mut errors = Vec::new();
        for cell in [0.008, 0.004, 0.002, 0.001] {
            let area = count_plane(&m, &r, cell) as f64 * cell * cell;
            errors.push((area - exact).abs() / exact);
        }
        // The map reports the same count.
        assert_relative_eq!(
            maps(&m, &settings(0.008))[0].measure,
            count_plane(&m, &r, 0.008) as f64 * 64e-6
        );
        assert!(errors[3] < 2e-3, "{errors:?}");
        assert!(errors[2] < 5e-3, "{errors:?}");
        assert!(errors[3] < errors[0], "{errors:?}");
    }

    #[test]
    fn along_track_is_the_plane_times_the_track() {
        let m = Model::default();
        // 0.54 m = 108 cells of 5 mm: the slab count is the plane count times 108 exactly.
        let maps = maps(&m, &settings(0.005));
        assert_relative_eq!(
            maps[1].measure,
            maps[0].measure * 0.54,
            max_relative = 1e-12
        );
        // With cells that do not divide the track the formula still holds to one cell layer.
        let maps = super::maps(&m, &settings(0.007));
        assert_relative_eq!(
            maps[1].measure,
            maps[0].measure * 0.54,
            max_relative = 0.007 / 0.54
        );
    }

    #[test]
    fn fixed_base_volume_converges_to_pappus() {
        let m = Model::default();
        let exact = exact_fixed_volume(&m);
        let r = ranges(&m);
        let coarse = maps(&m, &settings(0.01))[3].measure;
        let fine = count_swept(&m, &r, 0.004).1 as f64 * 0.004f64.powi(3);
        let (ec, ef) = ((coarse - exact).abs() / exact, (fine - exact).abs() / exact);
        assert!(ef < 5e-3, "fine {fine} vs {exact}: {ef}");
        assert!(ec < 2e-2, "coarse {coarse} vs {exact}: {ec}");
    }

    #[test]
    fn swept_membership_is_the_per_cell_ik_test() {
        let m = Model::default();
        let cell = 0.03;
        let r = ranges(&m);
        let g = *m.geometry();
        let reach = g.a2 + g.a3;
        let (full, fixed) = count_swept(&m, &r, cell);
        let ax = Axis::covering(-reach, reach, cell);
        let az = Axis::covering(g.d1 - reach, g.d1 + reach, cell);
        let ay = Axis::covering(r.track.min - reach, r.track.max + reach, cell);
        let (mut bf, mut bx) = (0, 0);
        for x in ax.centres() {
            for z in az.centres() {
                for y in ay.centres() {
                    let p = Vector3::new(x, y, z);
                    if !ik::feasible_track(&m, &p, true).expect("finite").is_empty() {
                        bf += 1;
                    }
                    if ik::solve_at(&m, &p, 0.0, true).is_ok() {
                        bx += 1;
                    }
                }
            }
        }
        assert_eq!((full, fixed), (bf, bx));
        assert!(fixed > 0 && full > fixed);
    }

    #[test]
    fn the_track_widens_the_workspace() {
        let m = Model::default();
        let maps = maps(&m, &WorkspaceSettings::default());
        let (plane, slab, full, fixed) = (
            maps[0].measure,
            maps[1].measure,
            maps[2].measure,
            maps[3].measure,
        );
        assert!(plane > 0.0 && slab > 0.0);
        // The swept volume lies between the fixed one and the fixed one plus the track times
        // the fixed workspace's X-Z shadow (at most the disc pi (a2 + a3)^2).
        assert!(full > fixed);
        assert!(full < fixed + 0.54 * PI * 0.31 * 0.31);
        // The paper's "much wider workspace": about 5.5 times the fixed-base volume.
        let ratio = full / fixed;
        assert!(ratio > 5.3 && ratio < 5.7, "{ratio}");
        // The swept volume has converged to about 1 % at the default cell.
        let r = ranges(&m);
        let half = count_swept(&m, &r, 0.0025).0 as f64 * 0.0025f64.powi(3);
        assert_relative_eq!(full, half, max_relative = 0.01);
        let text = table(&maps);
        assert!(text.contains("full / full_fixed_base = "), "{text}");
        for name in ["xz_plane", "along_track", "full", "full_fixed_base"] {
            assert!(text.contains(name));
        }
    }

    #[test]
    fn maps_are_deterministic() {
        let m = Model::default();
        let s = settings(0.01);
        assert_eq!(maps(&m, &s), maps(&m, &s));
    }

    #[test]
    fn degenerate_settings_and_limits() {
        // A model without limits still yields finite, non-empty maps (one turn, fixed base).
        let free = Model::default().without_limits();
        let maps = maps(&free, &settings(0.02));
        assert!(maps
            .iter()
            .all(|m| m.measure.is_finite() && !m.points.is_empty()));
        assert_eq!(
            maps[1].measure, 0.0,
            "a single base position sweeps no volume"
        );
        // A non-positive cell gives no measure but still the points.
        let none = super::maps(&Model::default(), &settings(0.0));
        assert!(none
            .iter()
            .all(|m| m.measure == 0.0 && !m.points.is_empty()));
    }
}
