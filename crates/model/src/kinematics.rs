//! Forward kinematics (eq. 1-3 of the paper), every joint frame, the tool Jacobian and the
//! Yoshikawa manipulability.
//!
//! Frames follow the modified Denavit-Hartenberg convention (Craig), Table 1:
//! `T_{i-1,i} = Rx(alpha_{i-1}) Dx(a_{i-1}) Rz(theta_i) Dz(d_i)`.
//!
//! | frame | from      | transform                         |
//! |-------|-----------|-----------------------------------|
//! | B     | 0         | `Dy(y_b)` (eq. 2)                 |
//! | 1     | B         | `Rz(theta1) Dz(d1)`               |
//! | 2     | 1         | `Rx(+90 deg) Rz(theta2)` (z2 = -y1) |
//! | 3     | 2         | `Dx(a2) Rz(theta3)`               |
//! | 4 (tool) | 3      | `Dx(a3)` (axes of frame 3)        |
//!
//! With `c1 = cos(theta1)`, `c23 = cos(theta2 + theta3)`, ... the tool pose is eq. 3:
//!
//! ```text
//! 0T4 = [ c1 c23  -c1 s23   s1   c1 (a2 c2 + a3 c23)
//!         s1 c23  -s1 s23  -c1   s1 (a2 c2 + a3 c23) + y_b
//!         s23      c23      0    d1 + a2 s2 + a3 s23
//!         0        0        0    1 ]
//! ```
//!
//! Every function here works on fixed-size nalgebra types and allocates nothing.

use crate::model::{Model, THETA1, THETA2, THETA3, Y_B};
use nalgebra::{
    Isometry3, Matrix3, Matrix3x4, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3,
    Vector4,
};

/// Sines and cosines of one configuration, shared by the closed forms below.
#[derive(Debug, Clone, Copy)]
struct Trig {
    c1: f64,
    s1: f64,
    c2: f64,
    s2: f64,
    c23: f64,
    s23: f64,
}

impl Trig {
    fn of(q: &Vector4<f64>) -> Self {
        let (s1, c1) = q[THETA1].sin_cos();
        let (s2, c2) = q[THETA2].sin_cos();
        let (s23, c23) = (q[THETA2] + q[THETA3]).sin_cos();
        Self {
            c1,
            s1,
            c2,
            s2,
            c23,
            s23,
        }
    }
}

/// Orientation of frames 3 and 4 in frame 0 (the 3x3 block of eq. 3).
fn rotation_03(t: &Trig) -> Matrix3<f64> {
    Matrix3::new(
        t.c1 * t.c23,
        -t.c1 * t.s23,
        t.s1,
        t.s1 * t.c23,
        -t.s1 * t.s23,
        -t.c1,
        t.s23,
        t.c23,
        0.0,
    )
}

/// Poses in frame 0 of frame B, frame 1, frame 2, frame 3 and the tool frame 4, in that order.
///
/// Each isometry maps coordinates in its frame to frame 0 (`p_0 = T * p_i`). They are composed
/// link by link from the modified DH transforms of Table 1, so `frames(..)[4]` equals
/// [`tool_transform`] (which is the closed form of eq. 3) to rounding.
pub fn frames(m: &Model, q: &Vector4<f64>) -> [Isometry3<f64>; 5] {
    let g = m.geometry();
    let z = Vector3::z_axis();
    let base = Isometry3::from_parts(
        Translation3::new(0.0, q[Y_B], 0.0),
        UnitQuaternion::identity(),
    );
    // B -> 1: Rz(theta1) Dz(d1).
    let t_b1 = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, g.d1),
        UnitQuaternion::from_axis_angle(&z, q[THETA1]),
    );
    // 1 -> 2: Rx(+pi/2) Rz(theta2).
    let t_12 = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_axis_angle(&z, q[THETA2]),
    );
    // 2 -> 3: Dx(a2) Rz(theta3).
    let t_23 = Isometry3::from_parts(
        Translation3::new(g.a2, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&z, q[THETA3]),
    );
    // 3 -> 4: Dx(a3).
    let t_34 = Isometry3::from_parts(
        Translation3::new(g.a3, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    let f1 = base * t_b1;
    let f2 = f1 * t_12;
    let f3 = f2 * t_23;
    let f4 = f3 * t_34;
    [base, f1, f2, f3, f4]
}

/// The homogeneous tool transform `0T_EE` of eq. 3, in closed form.
///
/// Its rotation block is that of frame 3 (the tool frame only translates by `a3` along x3);
/// its last column is [`tool_position`].
pub fn tool_transform(m: &Model, q: &Vector4<f64>) -> Matrix4<f64> {
    let t = Trig::of(q);
    let r = rotation_03(&t);
    let p = position_from(m, q, &t);
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&p);
    out
}

fn position_from(m: &Model, q: &Vector4<f64>, t: &Trig) -> Vector3<f64> {
    let g = m.geometry();
    let reach = g.a2 * t.c2 + g.a3 * t.c23;
    Vector3::new(
        t.c1 * reach,
        t.s1 * reach + q[Y_B],
        g.d1 + g.a2 * t.s2 + g.a3 * t.s23,
    )
}

/// Tool position in frame 0 (eq. 4-6), metres:
/// `X = c1 (a2 c2 + a3 c23)`, `Y = s1 (a2 c2 + a3 c23) + y_b`, `Z = d1 + a2 s2 + a3 s23`.
pub fn tool_position(m: &Model, q: &Vector4<f64>) -> Vector3<f64> {
    position_from(m, q, &Trig::of(q))
}

/// The positional Jacobian `d(tool position)/d(Theta)` (3x4, columns in Theta order), analytic.
///
/// With `r = a2 c2 + a3 c23` (horizontal reach) and `h = a2 s2 + a3 s23` (height above the
/// shoulder):
///
/// ```text
/// J = [ -s1 r   -c1 h   -c1 a3 s23   0
///        c1 r   -s1 h   -s1 a3 s23   1
///        0       r       a3 c23      0 ]
/// ```
pub fn jacobian(m: &Model, q: &Vector4<f64>) -> Matrix3x4<f64> {
    let g = m.geometry();
    let t = Trig::of(q);
    let r = g.a2 * t.c2 + g.a3 * t.c23;
    let h = g.a2 * t.s2 + g.a3 * t.s23;
    let a3s = g.a3 * t.s23;
    let a3c = g.a3 * t.c23;
    Matrix3x4::new(
        -t.s1 * r,
        -t.c1 * h,
        -t.c1 * a3s,
        0.0,
        t.c1 * r,
        -t.s1 * h,
        -t.s1 * a3s,
        1.0,
        0.0,
        r,
        a3c,
        0.0,
    )
}

/// Yoshikawa's manipulability `sqrt(det(J_arm J_armᵀ))` of the 3x3 arm part of the Jacobian
/// (columns theta1, theta2, theta3; the track is left out).
///
/// `J_arm` is square, so the measure equals `|det J_arm| = a2 a3 |sin(theta3)| |r|` with
/// `r = a2 c2 + a3 c23`: it vanishes with the elbow straight or folded (`sin(theta3) = 0`) and
/// with the tool on the shoulder's vertical axis (`r = 0`). Units: m³.
pub fn manipulability(m: &Model, q: &Vector4<f64>) -> f64 {
    let g = m.geometry();
    let r = g.a2 * q[THETA2].cos() + g.a3 * (q[THETA2] + q[THETA3]).cos();
    g.a2 * g.a3 * q[THETA3].sin().abs() * r.abs()
}

/// The modified DH link transform `Rx(alpha) Dx(a) Rz(theta) Dz(d)` as a homogeneous matrix.
///
/// Exposed so that tests and tools can rebuild eq. 3 from Table 1 independently of the closed
/// forms above.
pub fn dh_transform(alpha: f64, a: f64, theta: f64, d: f64) -> Matrix4<f64> {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha).to_homogeneous();
    let dx = Translation3::new(a, 0.0, 0.0).to_homogeneous();
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), theta).to_homogeneous();
    let dz = Translation3::new(0.0, 0.0, d).to_homogeneous();
    rx * dx * rz * dz
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NDOF;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
    use std::f64::consts::{FRAC_PI_2, PI};

    fn config() -> Config {
        Config {
            cases: 256,
            rng_algorithm: RngAlgorithm::ChaCha,
            rng_seed: RngSeed::Fixed(0x6b69_6e65),
            failure_persistence: None,
            ..Config::default()
        }
    }

    fn any_q() -> impl Strategy<Value = Vector4<f64>> {
        (-PI..PI, -PI..PI, -PI..PI, -1.0..1.0f64).prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d))
    }

    /// eq. 3 rebuilt as the product of Table 1's DH matrices and eq. 2.
    fn dh_product(m: &Model, q: &Vector4<f64>) -> Matrix4<f64> {
        let g = m.geometry();
        let t0b = Translation3::new(0.0, q[Y_B], 0.0).to_homogeneous();
        t0b * dh_transform(0.0, 0.0, q[THETA1], g.d1)
            * dh_transform(FRAC_PI_2, 0.0, q[THETA2], 0.0)
            * dh_transform(0.0, g.a2, q[THETA3], 0.0)
            * dh_transform(0.0, g.a3, 0.0, 0.0)
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn eq3_equals_the_dh_product(q in any_q()) {
            let m = Model::default();
            let closed = tool_transform(&m, &q);
            let product = dh_product(&m, &q);
            prop_assert!((closed - product).abs().max() < 1e-14, "{closed} vs {product}");
            let p = tool_position(&m, &q);
            prop_assert!((p - closed.fixed_view::<3, 1>(0, 3)).abs().max() < 1e-15);
        }

        #[test]
        fn last_frame_is_the_tool_transform(q in any_q()) {
            let m = Model::default();
            let f = frames(&m, &q);
            let tool = f[4].to_homogeneous();
            prop_assert!((tool - tool_transform(&m, &q)).abs().max() < 1e-14);
            // Each intermediate frame is the running DH product.
            let g = m.geometry();
            let mut t = Translation3::new(0.0, q[Y_B], 0.0).to_homogeneous();
            prop_assert!((f[0].to_homogeneous() - t).abs().max() < 1e-15);
            let links = [
                (0.0, 0.0, q[THETA1], g.d1),
                (FRAC_PI_2, 0.0, q[THETA2], 0.0),
                (0.0, g.a2, q[THETA3], 0.0),
                (0.0, g.a3, 0.0, 0.0),
            ];
            for (i, (al, a, th, d)) in links.into_iter().enumerate() {
                t *= dh_transform(al, a, th, d);
                prop_assert!((f[i + 1].to_homogeneous() - t).abs().max() < 1e-14, "frame {}", i + 1);
            }
        }

        #[test]
        fn jacobian_matches_central_differences(q in any_q()) {
            let m = Model::default();
            let j = jacobian(&m, &q);
            let h = 1e-6;
            for k in 0..NDOF {
                let mut qp = q;
                let mut qm = q;
                qp[k] += h;
                qm[k] -= h;
                let fd = (tool_position(&m, &qp) - tool_position(&m, &qm)) / (2.0 * h);
                // Central differences: truncation ~ h^2 |p'''| / 6 < 1e-13, rounding ~ 1e-16 / h.
                prop_assert!((fd - j.column(k)).abs().max() < 1e-9, "column {k}: {fd} vs {}", j.column(k));
            }
        }

        #[test]
        fn manipulability_is_yoshikawa(q in any_q()) {
            let m = Model::default();
            let ja = jacobian(&m, &q).fixed_view::<3, 3>(0, 0).into_owned();
            let yoshikawa = (ja * ja.transpose()).determinant().max(0.0).sqrt();
            prop_assert!((manipulability(&m, &q) - yoshikawa).abs() < 1e-12);
            prop_assert!((manipulability(&m, &q) - ja.determinant().abs()).abs() < 1e-15);
        }
    }

    #[test]
    fn frame_axes_follow_table1() {
        let m = Model::default();
        let q = Vector4::new(0.0, 0.0, 0.0, 0.2);
        let f = frames(&m, &q);
        // z2 = -y1 (alpha1 = +90 deg).
        let z2 = f[2].rotation * Vector3::z();
        let y1 = f[1].rotation * Vector3::y();
        assert_abs_diff_eq!(z2, -y1, epsilon = 1e-15);
        // Frame 1 is d1 above B, B is y_b along y0.
        assert_abs_diff_eq!(
            f[0].translation.vector,
            Vector3::new(0.0, 0.2, 0.0),
            epsilon = 0.0
        );
        assert_abs_diff_eq!(
            f[1].translation.vector,
            Vector3::new(0.0, 0.2, 0.10),
            epsilon = 1e-15
        );
        // Stretched arm along x0 at theta = 0.
        assert_abs_diff_eq!(
            tool_position(&m, &q),
            Vector3::new(0.31, 0.2, 0.10),
            epsilon = 1e-15
        );
        // theta2 = 90 deg lifts the upper arm straight up.
        let up = Vector4::new(0.0, FRAC_PI_2, 0.0, 0.0);
        assert_abs_diff_eq!(
            tool_position(&m, &up),
            Vector3::new(0.0, 0.0, 0.41),
            epsilon = 1e-15
        );
        // theta1 = 90 deg swings the arm to +y0.
        let side = Vector4::new(FRAC_PI_2, 0.0, 0.0, 0.0);
        assert_abs_diff_eq!(
            tool_position(&m, &side),
            Vector3::new(0.0, 0.31, 0.10),
            epsilon = 1e-15
        );
    }

    #[test]
    fn jacobian_track_column_is_y0() {
        let m = Model::default();
        let j = jacobian(&m, &Vector4::new(0.3, 0.4, 0.5, 0.1));
        assert_abs_diff_eq!(j.column(Y_B).into_owned(), Vector3::y(), epsilon = 0.0);
    }

    #[test]
    fn manipulability_vanishes_at_singularities() {
        let m = Model::default();
        assert_abs_diff_eq!(manipulability(&m, &Vector4::new(0.2, 0.3, 0.0, 0.0)), 0.0);
        // Tool on the shoulder's vertical axis: r = a2 c2 + a3 c23 = 0, here with theta2 = 0
        // and cos(theta3) = -a2/a3.
        let g = *m.geometry();
        let th3 = (-g.a2 / g.a3).acos();
        let q = Vector4::new(0.0, 0.0, th3, 0.0);
        assert_abs_diff_eq!(manipulability(&m, &q), 0.0, epsilon = 1e-17);
        // Closed form a2 a3 |s3| |r| elsewhere.
        let q = Vector4::new(1.0, 0.3, 0.9, 0.0);
        let r = g.a2 * 0.3f64.cos() + g.a3 * 1.2f64.cos();
        assert_abs_diff_eq!(
            manipulability(&m, &q),
            g.a2 * g.a3 * 0.9f64.sin() * r,
            epsilon = 1e-17
        );
    }
}
