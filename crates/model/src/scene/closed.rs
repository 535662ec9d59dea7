//! Closed forms for separated pairs of cores: point or segment against point, segment or box,
//! box against box when their axes are aligned (up to order and sign, as the chair's boxes and
//! the carriage on a straight piece of track are), and point or segment against a cylinder
//! (a one-dimensional convex minimisation along the segment, solved to rounding). Every other
//! pair (a box against a cylinder or a turned box), and every pair whose cores overlap, goes
//! to parry.

use super::Shape;
use nalgebra::{Isometry3, Point3, Vector3};

/// A core reduced for the closed forms: a segment `a + t d`, `t` in `[0, 1]` (a point when
/// `d = 0`), or a box of half extents `h` at pose `p`.
#[derive(Debug, Clone, Copy)]
enum Core {
    Segment(Vector3<f64>, Vector3<f64>),
    Box(Vector3<f64>, Isometry3<f64>),
    /// Radius, half height, pose (axis along local z).
    Cylinder(f64, f64, Isometry3<f64>),
}

fn reduce(s: &Shape, p: &Isometry3<f64>) -> Option<Core> {
    match *s {
        Shape::Sphere { .. } => Some(Core::Segment(p.translation.vector, Vector3::zeros())),
        Shape::Capsule { half_length, .. } => {
            let axis = p.rotation * Vector3::new(0.0, 0.0, half_length);
            Some(Core::Segment(p.translation.vector - axis, 2.0 * axis))
        }
        Shape::Box { half_extents } => Some(Core::Box(half_extents, *p)),
        Shape::Cylinder {
            radius,
            half_height,
        } => Some(Core::Cylinder(radius, half_height, *p)),
    }
}

/// Closest points of segments `a + s d` and `b + t e` (Ericson, *Real-Time Collision
/// Detection*, 5.1.9).
fn segment_segment(
    a: &Vector3<f64>,
    d: &Vector3<f64>,
    b: &Vector3<f64>,
    e: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let r = a - b;
    let (dd, ee, er) = (d.dot(d), e.dot(e), e.dot(&r));
    let (s, t) = if dd == 0.0 && ee == 0.0 {
        (0.0, 0.0)
    } else if dd == 0.0 {
        (0.0, (er / ee).clamp(0.0, 1.0))
    } else {
        let dr = d.dot(&r);
        if ee == 0.0 {
            ((-dr / dd).clamp(0.0, 1.0), 0.0)
        } else {
            let de = d.dot(e);
            let den = dd * ee - de * de;
            let mut s = if den > 0.0 {
                ((de * er - dr * ee) / den).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (de * s + er) / ee;
            if t < 0.0 {
                t = 0.0;
                s = (-dr / dd).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((de - dr) / dd).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    (a + d * s, b + e * t)
}

/// Closest points of the segment `a + t d` and the box of half extents `h` at `p`: the
/// squared distance to the box is convex and piecewise quadratic in `t`, with breaks where the
/// segment crosses a face plane; each piece is minimised exactly.
fn segment_box(
    a: &Vector3<f64>,
    d: &Vector3<f64>,
    h: &Vector3<f64>,
    p: &Isometry3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let la = p.inverse_transform_point(&Point3::from(*a)).coords;
    let ld = p.inverse_transform_vector(d);
    let mut breaks = [0.0; 8];
    let mut n = 0;
    breaks[n] = 0.0;
    n += 1;
    for i in 0..3 {
        if ld[i] != 0.0 {
            for side in [-h[i], h[i]] {
                let t = (side - la[i]) / ld[i];
                if t > 0.0 && t < 1.0 {
                    breaks[n] = t;
                    n += 1;
                }
            }
        }
    }
    breaks[n] = 1.0;
    n += 1;
    let breaks = &mut breaks[..n];
    breaks.sort_unstable_by(f64::total_cmp);
    let dist2 = |t: f64| {
        let x = la + ld * t;
        (x - x.zip_map(h, |v, hi| v.clamp(-hi, hi))).norm_squared()
    };
    let (mut best_t, mut best) = (0.0, dist2(0.0));
    for w in breaks.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let mid = la + ld * (0.5 * (t0 + t1));
        // On this piece each axis is below, inside or above its slab: a quadratic in t.
        let (mut qa, mut qb) = (0.0, 0.0);
        for i in 0..3 {
            let off = if mid[i] > h[i] {
                h[i]
            } else if mid[i] < -h[i] {
                -h[i]
            } else {
                continue;
            };
            qa += ld[i] * ld[i];
            qb += ld[i] * (la[i] - off);
        }
        let t = if qa > 0.0 {
            (-qb / qa).clamp(t0, t1)
        } else {
            t0
        };
        for c in [t, t1] {
            let v = dist2(c);
            if v < best {
                (best_t, best) = (c, v);
            }
        }
    }
    let x = la + ld * best_t;
    let y = x.zip_map(h, |v, hi| v.clamp(-hi, hi));
    (
        p.transform_point(&Point3::from(x)).coords,
        p.transform_point(&Point3::from(y)).coords,
    )
}

/// Closest points of the segment `a + t d` and the solid cylinder of radius `r`, half height
/// `h` (axis z) at `p`. The distance to a convex set is convex along the segment and its
/// derivative is `(x - proj(x)) . d / dist`, monotone in `t`: its root is bracketed and found
/// by the Illinois variant of regula falsi. `None` when the segment enters the cylinder.
fn segment_cylinder(
    a: &Vector3<f64>,
    d: &Vector3<f64>,
    r: f64,
    h: f64,
    p: &Isometry3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let la = p.inverse_transform_point(&Point3::from(*a)).coords;
    let ld = p.inverse_transform_vector(d);
    let proj = |x: &Vector3<f64>| {
        let rho = x.x.hypot(x.y);
        let k = if rho > r { r / rho } else { 1.0 };
        Vector3::new(x.x * k, x.y * k, x.z.clamp(-h, h))
    };
    let slope = |t: f64| {
        let x = la + ld * t;
        (x - proj(&x)).dot(&ld)
    };
    let t = if ld == Vector3::zeros() {
        0.0
    } else {
        let (mut t0, mut t1) = (0.0, 1.0);
        let (mut g0, mut g1) = (slope(t0), slope(t1));
        if g0 >= 0.0 {
            0.0
        } else if g1 <= 0.0 {
            1.0
        } else {
            let mut side = 0;
            let mut t = 0.5;
            for _ in 0..200 {
                t = (t0 * g1 - t1 * g0) / (g1 - g0);
                if !(t > t0 && t < t1) {
                    t = 0.5 * (t0 + t1);
                }
                let g = slope(t);
                if g == 0.0 || t1 - t0 <= 4.0 * f64::EPSILON {
                    break;
                }
                if g < 0.0 {
                    (t0, g0) = (t, g);
                    if side == -1 {
                        g1 *= 0.5;
                    }
                    side = -1;
                } else {
                    (t1, g1) = (t, g);
                    if side == 1 {
                        g0 *= 0.5;
                    }
                    side = 1;
                }
            }
            t
        }
    };
    let x = la + ld * t;
    let y = proj(&x);
    ((x - y).norm() > 1e-12).then(|| {
        (
            p.transform_point(&Point3::from(x)).coords,
            p.transform_point(&Point3::from(y)).coords,
        )
    })
}

/// Closest points of two boxes whose axes are aligned (the relative rotation a signed
/// permutation within 1e-12), else `None`.
fn box_box(
    ha: &Vector3<f64>,
    pa: &Isometry3<f64>,
    hb: &Vector3<f64>,
    pb: &Isometry3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let r = (pa.rotation.inverse() * pb.rotation).to_rotation_matrix();
    let m = r.matrix();
    if m.iter()
        .any(|v| v.abs() > 1e-12 && (1.0 - v.abs()).abs() > 1e-12)
    {
        return None;
    }
    let c = pa
        .inverse_transform_point(&Point3::from(pb.translation.vector))
        .coords;
    let hb = m.abs() * hb;
    let (mut p1, mut p2) = (Vector3::zeros(), Vector3::zeros());
    for i in 0..3 {
        let (lo, hi) = (c[i] - hb[i], c[i] + hb[i]);
        (p1[i], p2[i]) = if lo > ha[i] {
            (ha[i], lo)
        } else if hi < -ha[i] {
            (-ha[i], hi)
        } else {
            let mid = 0.5 * (lo.max(-ha[i]) + hi.min(ha[i]));
            (mid, mid)
        };
    }
    Some((
        pa.transform_point(&Point3::from(p1)).coords,
        pa.transform_point(&Point3::from(p2)).coords,
    ))
}

/// The closest points of the cores of `a` and `b` when a closed form applies and the cores
/// are apart; `None` otherwise.
pub(super) fn closest(
    a: &Shape,
    pa: &Isometry3<f64>,
    b: &Shape,
    pb: &Isometry3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let (p1, p2) = match (reduce(a, pa)?, reduce(b, pb)?) {
        (Core::Segment(a, d), Core::Segment(b, e)) => segment_segment(&a, &d, &b, &e),
        (Core::Segment(a, d), Core::Box(h, p)) => segment_box(&a, &d, &h, &p),
        (Core::Box(h, p), Core::Segment(b, e)) => {
            let (q2, q1) = segment_box(&b, &e, &h, &p);
            (q1, q2)
        }
        (Core::Box(ha, pa), Core::Box(hb, pb)) => box_box(&ha, &pa, &hb, &pb)?,
        (Core::Segment(a, d), Core::Cylinder(r, h, p)) => segment_cylinder(&a, &d, r, h, &p)?,
        (Core::Cylinder(r, h, p), Core::Segment(b, e)) => {
            let (q2, q1) = segment_cylinder(&b, &e, r, h, &p)?;
            (q1, q2)
        }
        (Core::Cylinder(..), _) | (_, Core::Cylinder(..)) => return None,
    };
    // Touching or overlapping cores: the depth is parry's.
    ((p2 - p1).norm() > 1e-12).then_some((p1, p2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn pose(rng: &mut StdRng, turned: bool) -> Isometry3<f64> {
        let t = Translation3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
        );
        let r = if turned {
            UnitQuaternion::from_euler_angles(
                rng.random_range(-3.2..3.2),
                rng.random_range(-3.2..3.2),
                rng.random_range(-3.2..3.2),
            )
        } else {
            // A signed permutation: quarter turns about z and x.
            UnitQuaternion::from_euler_angles(
                std::f64::consts::FRAC_PI_2 * f64::from(rng.random_range(0..4u8)),
                0.0,
                std::f64::consts::FRAC_PI_2 * f64::from(rng.random_range(0..4u8)),
            )
        };
        Isometry3::from_parts(t, r)
    }

    /// The closed forms against parry's GJK on the same cores (and its refinement on the
    /// cylinder), on seeded random pairs that are apart.
    #[test]
    fn closed_forms_agree_with_parry() {
        let mut rng = StdRng::seed_from_u64(11);
        let mut worst: f64 = 0.0;
        let mut compared = 0;
        for k in 0..3000 {
            let cap = Shape::Capsule {
                radius: 0.01,
                half_length: rng.random_range(0.0..0.3),
            };
            let cube = Shape::Box {
                half_extents: Vector3::new(
                    rng.random_range(0.01..0.3),
                    rng.random_range(0.01..0.3),
                    rng.random_range(0.01..0.3),
                ),
            };
            let wheel = Shape::Cylinder {
                radius: rng.random_range(0.01..0.3),
                half_height: rng.random_range(0.01..0.2),
            };
            let (a, b, aligned) = match k % 3 {
                0 => (cap, cube, false),
                1 => (cap, wheel, false),
                _ => (cube, cube, true),
            };
            let (pa, pb) = (pose(&mut rng, !aligned), pose(&mut rng, !aligned));
            let Some((p1, p2)) = closest(&a, &pa, &b, &pb) else {
                continue;
            };
            let ours = (p2 - p1).norm();
            let (theirs, _) = super::super::distance::parry_only(&a, &pa, &b, &pb);
            let radius = if matches!(a, Shape::Capsule { .. }) {
                0.01
            } else {
                0.0
            };
            worst = worst.max((ours - radius - theirs).abs());
            compared += 1;
        }
        assert!(compared > 2000, "{compared}");
        assert!(worst < 1e-9, "largest difference {worst:e}");
    }
}
