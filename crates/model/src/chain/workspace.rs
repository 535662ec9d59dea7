//! Reachable volumes of the chain and the reach of two places that matter to the user: the
//! floor and the mouth (the paper's "pick up things from the ground, or reach something to
//! the person's head or face").
//!
//! The measure is grid membership as in [`crate::workspace`]: cubes of side `cell` aligned
//! with frame 0 (boundaries on multiples of `cell`), a cube counting when its centre has an
//! in-limit solution. Without a rail a centre is tested by [`super::ik::reachable_at_z`] (the
//! exact feasible-`s` search, stopping at the first feasible piece). With a rail the reachable
//! set is the 4-DOF set swept along the rail: a cube at height `z` counts when the 4-DOF grid
//! (on the same `x`, `y` column) has a reachable cube at `z - z_b` for some `z_b` in the rail's
//! range, with `z_b` on the grid's multiples of `cell` (exact when the rail's ends are multiples
//! of `cell`, else an O(cell) boundary error like the grid's own). Deterministic, no random numbers.
//!
//! The chair frame ([`Chair`]) is the one of `docs/model.md`.

use super::ik::{reachable_at_z, solve, ChainPolicy};
use super::{Chain, S, Z_B};
use crate::model::Range;
use nalgebra::Vector3;

/// The chair frame's dimensions used for the reach figures (frame 0: origin at the rear end of
/// the right armrest's track on the armrest's top, x0 to the user's right, y0 forward, z0 up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chair {
    /// Height of the floor in frame 0, m (the armrest's top is 0.70 m above the floor).
    pub floor_z: f64,
    /// The user's mouth in frame 0, m (seated, centred between the armrests).
    pub mouth: Vector3<f64>,
}

impl Default for Chair {
    /// Floor at `z = -0.70` m; mouth at `(-0.25, 0.15, 0.45)` m: centred between the armrest
    /// tracks (x = 0 and x = -0.50), 15 cm ahead of the tracks' rear ends, 1.15 m above the
    /// floor.
    fn default() -> Self {
        Self {
            floor_z: -0.70,
            mouth: Vector3::new(-0.25, 0.15, 0.45),
        }
    }
}

/// Where the base may be for a volume: anywhere on the chain, or held at one `s` (a fixed
/// mount, the rail ignored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaseSet {
    /// Fixed at arc length `s` and `z_b = 0`.
    Fixed(f64),
    /// Anywhere on the track (and rail).
    Chain,
}

/// A measured reachable set.
#[derive(Debug, Clone, PartialEq)]
pub struct Reach {
    /// Volume, m³.
    pub volume: f64,
    /// Reachable cubes.
    pub cells: usize,
    /// Side of the cubes, m.
    pub cell: f64,
    /// The reachable area of the floor plane (`chair.floor_z`), m² (cells of the layer that
    /// holds the floor height).
    pub floor_area: f64,
    /// Lowest and highest reachable cube centre, m (NaN when nothing is reachable).
    pub z_range: Range,
}

/// Grid axis: cell centres covering `[lo, hi]`, boundaries on multiples of `h`.
fn axis(lo: f64, hi: f64, h: f64) -> (f64, usize) {
    let a = (lo / h).floor();
    let b = (hi / h).ceil();
    (a * h, (b - a).max(1.0) as usize)
}

/// The reachable volume of `c` with the base in `base`, cubes of side `cell` (m, > 0).
pub fn reach(c: &Chain, base: BaseSet, cell: f64, chair: &Chair) -> Reach {
    reach_visit(c, base, cell, chair, &mut |_| {})
}

/// [`reach`], calling `visit` with the centre of every reachable cube (in x, then y, then z
/// order: z varies fastest), e.g. to draw the reachable set.
pub fn reach_visit(
    c: &Chain,
    base: BaseSet,
    cell: f64,
    chair: &Chair,
    visit: &mut dyn FnMut(Vector3<f64>),
) -> Reach {
    let g = c.model().geometry();
    let r = g.a2 + g.a3;
    let lim = c.position_limits();
    // Horizontal bounding box of the base's path.
    let (s_lo, s_hi) = match base {
        BaseSet::Fixed(s) => (s, s),
        BaseSet::Chain => (lim[S].min, lim[S].max),
    };
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for k in 0..=1000 {
        let p = c.track().at(s_lo + (s_hi - s_lo) * k as f64 / 1000.0).p;
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        y0 = y0.min(p.y);
        y1 = y1.max(p.y);
    }
    let rail = match (base, c.rail()) {
        (BaseSet::Chain, Some(rl)) => rl.range,
        _ => Range::new(0.0, 0.0),
    };
    let (xs, nx) = axis(x0 - r, x1 + r, cell);
    let (ys, ny) = axis(y0 - r, y1 + r, cell);
    // The 4-DOF grid at z_b = 0, then swept along the rail's cell multiples.
    let (zs, nz) = axis(g.d1 - r, g.d1 + r, cell);
    let four = c.with_rail(None);
    let k_lo = (rail.min / cell).ceil() as i64;
    let k_hi = (rail.max / cell).floor() as i64;
    let (zs5, nz5) = axis(
        g.d1 - r + k_lo as f64 * cell,
        g.d1 + r + k_hi as f64 * cell,
        cell,
    );
    let offset = ((zs - zs5) / cell).round() as i64;
    let mut cells = 0usize;
    let mut floor = 0usize;
    let mut zmin = f64::INFINITY;
    let mut zmax = f64::NEG_INFINITY;
    let floor_k = ((chair.floor_z - zs5) / cell).floor() as i64;
    let mut column = vec![false; nz];
    let mut swept = vec![false; nz5];
    for i in 0..nx {
        let x = xs + (i as f64 + 0.5) * cell;
        for j in 0..ny {
            let y = ys + (j as f64 + 0.5) * cell;
            for (k, col) in column.iter_mut().enumerate() {
                let z = zs + (k as f64 + 0.5) * cell;
                let t = Vector3::new(x, y, z);
                *col = match base {
                    BaseSet::Fixed(s) => super::ik::solve_at(&four, &t, s, 0.0, true).is_ok(),
                    BaseSet::Chain => reachable_at_z(&four, &t, 0.0, true),
                };
            }
            swept.iter_mut().for_each(|v| *v = false);
            for (k, col) in column.iter().enumerate() {
                if *col {
                    for dk in k_lo..=k_hi {
                        let kk = k as i64 + offset + dk;
                        if (0..nz5 as i64).contains(&kk) {
                            swept[kk as usize] = true;
                        }
                    }
                }
            }
            for (k, v) in swept.iter().enumerate() {
                if *v {
                    cells += 1;
                    let z = zs5 + (k as f64 + 0.5) * cell;
                    visit(Vector3::new(x, y, z));
                    zmin = zmin.min(z);
                    zmax = zmax.max(z);
                    if k as i64 == floor_k {
                        floor += 1;
                    }
                }
            }
        }
    }
    Reach {
        volume: cells as f64 * cell * cell * cell,
        cells,
        cell,
        floor_area: floor as f64 * cell * cell,
        z_range: if cells > 0 {
            Range::new(zmin, zmax)
        } else {
            Range::new(f64::NAN, f64::NAN)
        },
    }
}

/// Whether `c` reaches the user's mouth, and from where: `Ok((s, z_b))` nearest to `(0, 0)`,
/// or the reason it cannot (e.g. out of reach by so many mm).
pub fn reaches_mouth(c: &Chain, chair: &Chair) -> Result<(f64, f64), super::ik::ChainIkError> {
    let q = solve(
        c,
        &chair.mouth,
        &ChainPolicy::Nearest { s: 0.0, z_b: 0.0 },
        true,
    )?;
    Ok((q[S], q[Z_B]))
}
