//! Signed distance of two [`Shape`]s with parry.
//!
//! A sphere is its centre and a capsule its axis segment, dilated by the radius; a box and a
//! cylinder have radius 0. When the cores are apart the signed distance is theirs (parry's
//! closest points) minus both radii, exact whether the dilated shapes touch or not; when the
//! cores overlap it is minus the penetration depth of the whole shapes (parry's contact:
//! GJK/EPA or its closed forms). Cylinders are along z here and along y in parry.
//!
//! Separated cores that are points, segments or boxes, save box against box, have closed
//! forms (`closed.rs`); the rest go to parry. parry's GJK stops within a relative tolerance of
//! about 5e-8, which on a curved core (a cylinder) leaves errors near 1e-6 m, so a pair with a
//! cylinder is refined by alternating projections (closest point of one core to the other's
//! current point and back), which for convex sets decreases the distance monotonically to the
//! minimum.

use super::{closed, Shape};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query::{self, ClosestPoints};
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Segment, Shape as ParryShape};

/// The core of a shape (what parry measures) and its radius.
enum Core {
    Point(Ball),
    Segment(Segment),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

impl Core {
    fn shape(&self) -> &dyn ParryShape {
        match self {
            Core::Point(b) => b,
            Core::Segment(s) => s,
            Core::Cuboid(c) => c,
            Core::Cylinder(c) => c,
        }
    }
}

fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn back(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

fn pose(p: &Isometry3<f64>) -> Pose {
    let q = p.rotation.quaternion();
    Pose::from_parts(
        vector(&p.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// Rounds of the alternating projections at most, and the step that ends them, m.
const REFINE_ROUNDS: usize = 500;
const REFINE_STEP: f64 = 1e-14;

/// The closest point of core `s` (at `p`, our convention: cylinders along z) to `x`; a point
/// inside a solid core is its own closest point.
fn project(s: &Shape, p: &Isometry3<f64>, x: &Vector3<f64>) -> Vector3<f64> {
    let l = p.inverse_transform_point(&(*x).into()).coords;
    let local = match *s {
        Shape::Sphere { .. } => Vector3::zeros(),
        Shape::Capsule { half_length, .. } => {
            Vector3::new(0.0, 0.0, l.z.clamp(-half_length, half_length))
        }
        Shape::Box { half_extents: h } => Vector3::new(
            l.x.clamp(-h.x, h.x),
            l.y.clamp(-h.y, h.y),
            l.z.clamp(-h.z, h.z),
        ),
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            let rho = l.x.hypot(l.y);
            let k = if rho > radius { radius / rho } else { 1.0 };
            Vector3::new(l.x * k, l.y * k, l.z.clamp(-half_height, half_height))
        }
    };
    p.transform_point(&local.into()).coords
}

/// Alternating projections between the cores from the pair `(p1, p2)`.
fn refine(
    a: &Shape,
    pa: &Isometry3<f64>,
    b: &Shape,
    pb: &Isometry3<f64>,
    mut p1: Vector3<f64>,
    mut p2: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    for _ in 0..REFINE_ROUNDS {
        let q1 = project(a, pa, &p2);
        let q2 = project(b, pb, &q1);
        let step = (q1 - p1).norm() + (q2 - p2).norm();
        if (q2 - q1).norm() <= (p2 - p1).norm() {
            (p1, p2) = (q1, q2);
        }
        if step <= REFINE_STEP {
            break;
        }
    }
    (p1, p2)
}

fn radius(s: &Shape) -> f64 {
    match *s {
        Shape::Sphere { radius } | Shape::Capsule { radius, .. } => radius,
        Shape::Box { .. } | Shape::Cylinder { .. } => 0.0,
    }
}

/// A core with a curved surface, where parry's GJK converges only to its tolerance.
fn curved(s: &Shape) -> bool {
    matches!(s, Shape::Cylinder { .. })
}

/// The core, its pose for parry, and the radius.
fn core(s: &Shape, p: &Isometry3<f64>) -> (Core, Pose, f64) {
    match *s {
        Shape::Sphere { radius } => (Core::Point(Ball::new(0.0)), pose(p), radius),
        Shape::Capsule {
            radius,
            half_length,
        } => {
            let h = Vector::new(0.0, 0.0, half_length);
            let core = if half_length > 0.0 {
                Core::Segment(Segment::new(-h, h))
            } else {
                Core::Point(Ball::new(0.0))
            };
            (core, pose(p), radius)
        }
        Shape::Box { half_extents } => (
            Core::Cuboid(Cuboid::new(vector(&half_extents))),
            pose(p),
            0.0,
        ),
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            // parry's axis y onto our z: Rx(+90 deg) maps y to z.
            let y_to_z =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
            (
                Core::Cylinder(Cylinder::new(half_height, radius)),
                pose(&(p * y_to_z)),
                0.0,
            )
        }
    }
}

/// Signed distance of `a` at `pa` and `b` at `pb` (m; minus the penetration depth when they
/// overlap) and the closest (or deepest) points on `a` and on `b`, frame 0.
pub(super) fn signed(
    a: &Shape,
    pa: &Isometry3<f64>,
    b: &Shape,
    pb: &Isometry3<f64>,
) -> (f64, [Vector3<f64>; 2]) {
    let (ra, rb) = (radius(a), radius(b));
    if let Some((p1, p2)) = closed::closest(a, pa, b, pb) {
        let d = (p2 - p1).norm();
        let n = (p2 - p1) / d;
        return (d - ra - rb, [p1 + n * ra, p2 - n * rb]);
    }
    parry_only(a, pa, b, pb)
}

/// [`signed`] through parry alone (no closed form).
pub(super) fn parry_only(
    a: &Shape,
    pa: &Isometry3<f64>,
    b: &Shape,
    pb: &Isometry3<f64>,
) -> (f64, [Vector3<f64>; 2]) {
    let (ra, rb) = (radius(a), radius(b));
    let (ca, qa, _) = core(a, pa);
    let (cb, qb, _) = core(b, pb);
    let (d, p1, p2, n) = match query::closest_points(&qa, ca.shape(), &qb, cb.shape(), f64::MAX) {
        Ok(ClosestPoints::WithinMargin(p1, p2)) => {
            let (p1, p2) = if curved(a) || curved(b) {
                refine(a, pa, b, pb, back(p1), back(p2))
            } else {
                (back(p1), back(p2))
            };
            let d = (p2 - p1).norm();
            (d, p1, p2, (p2 - p1) / d)
        }
        // Overlapping cores: the depth of the whole shapes (EPA).
        _ => {
            let (fa, fb) = (full(a), full(b));
            return match query::contact(&qa, fa.shape(), &qb, fb.shape(), 0.0) {
                Ok(Some(c)) => (c.dist, [back(c.point1), back(c.point2)]),
                // No contact reported for touching shapes: distance 0 at the midpoint.
                _ => {
                    let m = 0.5 * (pa.translation.vector + pb.translation.vector);
                    (0.0, [m, m])
                }
            };
        }
    };
    (d - ra - rb, [p1 + n * ra, p2 - n * rb])
}

/// A whole shape for parry (the radius included).
enum Full {
    Ball(Ball),
    Capsule(Capsule),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

impl Full {
    fn shape(&self) -> &dyn ParryShape {
        match self {
            Full::Ball(b) => b,
            Full::Capsule(c) => c,
            Full::Cuboid(c) => c,
            Full::Cylinder(c) => c,
        }
    }
}

fn full(s: &Shape) -> Full {
    match *s {
        Shape::Sphere { radius } => Full::Ball(Ball::new(radius)),
        Shape::Capsule {
            radius,
            half_length,
        } => Full::Capsule(Capsule::new_z(half_length, radius)),
        Shape::Box { half_extents } => Full::Cuboid(Cuboid::new(vector(&half_extents))),
        Shape::Cylinder {
            radius,
            half_height,
        } => Full::Cylinder(Cylinder::new(half_height, radius)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use nalgebra::Translation3;

    fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
    }

    #[test]
    fn spheres_capsules_boxes_and_cylinders_by_hand() {
        let ball = Shape::Sphere { radius: 0.1 };
        let (d, p) = signed(&ball, &at(0.0, 0.0, 0.0), &ball, &at(0.5, 0.0, 0.0));
        assert_abs_diff_eq!(d, 0.3, epsilon = 1e-15);
        assert_abs_diff_eq!(p[0], Vector3::new(0.1, 0.0, 0.0), epsilon = 1e-15);
        assert_abs_diff_eq!(p[1], Vector3::new(0.4, 0.0, 0.0), epsilon = 1e-15);
        // Overlapping by 0.05.
        let (d, _) = signed(&ball, &at(0.0, 0.0, 0.0), &ball, &at(0.15, 0.0, 0.0));
        assert_abs_diff_eq!(d, -0.05, epsilon = 1e-15);
        // A capsule along z above a box: the cap's lowest point 0.2 above the top face.
        let cap = Shape::Capsule {
            radius: 0.05,
            half_length: 0.1,
        };
        let slab = Shape::Box {
            half_extents: Vector3::new(1.0, 1.0, 0.1),
        };
        let (d, p) = signed(&cap, &at(0.3, 0.2, 0.45), &slab, &at(0.0, 0.0, 0.0));
        assert_abs_diff_eq!(d, 0.2, epsilon = 1e-12);
        assert_abs_diff_eq!(p[1].z, 0.1, epsilon = 1e-12);
        // The capsule sunk 0.03 into the box.
        let (d, _) = signed(&cap, &at(0.3, 0.2, 0.22), &slab, &at(0.0, 0.0, 0.0));
        assert_abs_diff_eq!(d, -0.03, epsilon = 1e-12);
        // A cylinder along z (radius 0.3) beside a sphere on the x axis.
        let wheel = Shape::Cylinder {
            radius: 0.3,
            half_height: 0.02,
        };
        let (d, _) = signed(&wheel, &at(0.0, 0.0, 0.0), &ball, &at(0.6, 0.0, 0.0));
        assert_abs_diff_eq!(d, 0.2, epsilon = 1e-9);
        // ... and above it along z: its half height counts, not its radius.
        let (d, _) = signed(&wheel, &at(0.0, 0.0, 0.0), &ball, &at(0.0, 0.0, 0.5));
        assert_abs_diff_eq!(d, 0.38, epsilon = 1e-9);
    }
}
