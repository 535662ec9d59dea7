//! Joint-space dynamics in closed form (the paper's eq. 27-34, corrected; see
//! `docs/dynamics.md`):
//!
//! ```text
//! tau = M(Theta) Theta'' + V(Theta, Theta') + G(Theta)
//! Theta = [theta1, theta2, theta3, y_b],  tau = [tau1, tau2, tau3, F4]
//! ```
//!
//! The expressions come from a symbolic Lagrangian derivation (`tools/derive_dynamics.py`,
//! emitted into the private module `dynamics_generated`), written on the lumped inertial
//! parameters of [`Model::lumped`], which the generated code reads straight off the model.
//! The paper writes the gravity term as `G(Theta) g`; here the gravity vector of
//! [`Model::gravity`] is folded into `G`, which is therefore a plain vector of generalised
//! forces, `G = dU/dTheta`.
//!
//! [`crate::chain::rnea`] computes the same quantities by an independent Newton-Euler recursion
//! over the bodies (on the straight chain of the same model); the tests hold the two together.

use crate::dynamics_generated as gen;
use crate::model::{Model, NDOF};
use nalgebra::{Matrix4, Vector4};

/// Why a dynamics computation was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// An input is NaN or infinite.
    #[error("{field}[{index}] = {value} is not finite")]
    NonFinite {
        /// Which input: `q`, `qd`, `tau` or `dt`.
        field: &'static str,
        /// Index into that input (Theta order; 0 for a scalar).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The mass matrix is not positive definite (to working precision): the LDLᵀ pivot of
    /// coordinate `pivot` (Theta order; pivots are taken y_b, theta3, theta2, theta1) came out
    /// as `value`, not above `1e-12` times the trace of the joint block of M (joints, kg·m²)
    /// or not positive (the track, kg).
    /// Only degenerate models get here, e.g. point masses all on the turntable axis with the
    /// arm pointing straight up.
    #[error("mass matrix is not positive definite: pivot {pivot} is {value}")]
    NotPositiveDefinite {
        /// Coordinate (Theta order) whose pivot failed.
        pivot: usize,
        /// Its value.
        value: f64,
    },
}

/// M, V and G at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms {
    /// Mass matrix M(Theta), symmetric positive definite.
    pub mass_matrix: Matrix4<f64>,
    /// Velocity (Coriolis and centrifugal) terms V(Theta, Theta') = C(Theta, Theta') Theta'.
    pub velocity: Vector4<f64>,
    /// Gravity terms G(Theta) = dU/dTheta, gravity folded in (the paper's `G(Theta) g`).
    pub gravity: Vector4<f64>,
}

/// Kinetic and potential energy at one state, J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    /// `1/2 Theta'^T M Theta'`.
    pub kinetic: f64,
    /// `-g^T sum_i m_i p_ci`, summed over every body including the carriage and payload, with
    /// `p_ci` the centre of mass in frame 0: zero when the system's centre of mass is at the
    /// origin of frame 0 (or lies in the plane through it normal to gravity).
    pub potential: f64,
}

impl Energy {
    /// Kinetic plus potential energy.
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential
    }
}

/// Sines and cosines of q1, q2, q3 and q2 + q3 (the last by the addition formulas).
#[inline(always)]
fn trig(q: &Vector4<f64>) -> gen::Trig {
    let (s1, c1) = q[0].sin_cos();
    let (s2, c2) = q[1].sin_cos();
    let (s3, c3) = q[2].sin_cos();
    gen::Trig {
        s1,
        c1,
        s2,
        c2,
        s3,
        c3,
        s23: s2 * c3 + c2 * s3,
        c23: c2 * c3 - s2 * s3,
        yb: q[3],
    }
}

#[inline(always)]
fn arr(v: &Vector4<f64>) -> [f64; 4] {
    [v[0], v[1], v[2], v[3]]
}

/// The symmetric 4×4 matrix of an upper triangle stored row by row.
#[inline(always)]
fn unpack(m: &[f64; 10]) -> Matrix4<f64> {
    #[rustfmt::skip]
    let full = Matrix4::new(
        m[0], m[1], m[2], m[3],
        m[1], m[4], m[5], m[6],
        m[2], m[5], m[7], m[8],
        m[3], m[6], m[8], m[9],
    );
    full
}

/// Mass matrix M(Theta) of eq. 31.
#[inline]
pub fn mass_matrix(m: &Model, q: &Vector4<f64>) -> Matrix4<f64> {
    let mut out = [0.0; 10];
    gen::mass_matrix(m, &trig(q), &mut out);
    unpack(&out)
}

/// Velocity terms V(Theta, Theta') of eq. 31 (Coriolis and centrifugal generalised forces).
#[inline]
pub fn velocity_terms(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Vector4<f64> {
    let mut out = [0.0; 4];
    gen::velocity_terms(m, &trig(q), &arr(qd), &mut out);
    Vector4::from(out)
}

/// The Coriolis matrix C(Theta, Theta') built from the Christoffel symbols of M, so that
/// `V = C Theta'` and `M' - 2 C` is skew-symmetric.
pub fn coriolis_matrix(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Matrix4<f64> {
    let mut c = [0.0; 16];
    gen::coriolis_matrix(m, &trig(q), &arr(qd), &mut c);
    Matrix4::from_row_slice(&c)
}

/// Gravity terms `G = dU/dTheta` (the paper's `G(Theta) g` with g folded in), N·m and N.
#[inline]
pub fn gravity_terms(m: &Model, q: &Vector4<f64>) -> Vector4<f64> {
    let mut out = [0.0; 4];
    gen::gravity_terms(m, &trig(q), &mut out);
    Vector4::from(out)
}

/// M, V and G together, sharing the trigonometry and common subexpressions.
#[inline]
pub fn terms(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Terms {
    let (mut mm, mut v, mut g) = ([0.0; 10], [0.0; 4], [0.0; 4]);
    gen::terms(m, &trig(q), &arr(qd), &mut mm, &mut v, &mut g);
    Terms {
        mass_matrix: unpack(&mm),
        velocity: Vector4::from(v),
        gravity: Vector4::from(g),
    }
}

/// Inverse dynamics, eq. 31: `tau = M(Theta) Theta'' + V(Theta, Theta') + G(Theta)`.
/// Inputs are not checked: NaN in, NaN out.
#[inline]
pub fn inverse_dynamics(
    m: &Model,
    q: &Vector4<f64>,
    qd: &Vector4<f64>,
    qdd: &Vector4<f64>,
) -> Vector4<f64> {
    let mut out = [0.0; 4];
    gen::inverse_dynamics(m, &trig(q), &arr(qd), &arr(qdd), &mut out);
    Vector4::from(out)
}

fn check_finite(field: &'static str, v: &Vector4<f64>) -> Result<(), DynamicsError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(DynamicsError::NonFinite {
            field,
            index,
            value: v[index],
        }),
    }
}

/// A pivot below this fraction of its scale counts as not positive definite.
const PIVOT_TOL: f64 = 1e-12;

/// Solve `M x = b` for the symmetric mass matrix packed as `gen::mass_matrix` writes it (upper
/// triangle, row by row), by a block LDLᵀ (Cholesky) factorisation with the pivots taken in the
/// order y_b, theta3, theta2, theta1, two at a time:
///
/// ```text
/// M = [A B; Bᵀ D],  A over (theta1, theta2),  D over (theta3, y_b)
/// S = A - B D⁻¹ Bᵀ,  S x_Q = b_Q - B D⁻¹ b_P,  x_P = D⁻¹ (b_P - Bᵀ x_Q)
/// ```
///
/// The scalar pivots are those of LDLᵀ in that order: `M33`, `det D / M33`, `S11`,
/// `det S / S11`. Both diagonal entries of D (the total mass and the forearm's inertia about
/// z3) are independent of the state, and the 2×2 blocks need one division each, so only two
/// divisions lie on the critical path. Fully unrolled, no allocation, no general inverse.
///
/// A joint pivot (kg·m²) must exceed `PIVOT_TOL` times the trace of the joint block, the
/// track's (kg) must be positive; a failure names the coordinate (Theta order).
#[inline(always)]
fn solve_mass(a: &[f64; 10], b: &[f64; 4]) -> Result<[f64; 4], DynamicsError> {
    let [m00, m01, m02, m03, m11, m12, m13, m22, m23, m33] = *a;
    let tol = PIVOT_TOL * (m00 + m11 + m22);
    let refuse = |pivot: usize, value: f64| DynamicsError::NotPositiveDefinite { pivot, value };
    // `x > t` is false for NaN, so `!above(..)` refuses NaN too.
    let above = |x: f64, t: f64| x > t;
    if !above(m33, 0.0) {
        return Err(refuse(3, m33));
    }
    // D = [[m22, m23], [m23, m33]] over (theta3, y_b).
    let det_d = m22 * m33 - m23 * m23;
    if !above(det_d, tol * m33) {
        return Err(refuse(2, det_d / m33));
    }
    let inv_d = 1.0 / det_d;
    let (e00, e01, e11) = (m33 * inv_d, -m23 * inv_d, m22 * inv_d); // D⁻¹
                                                                    // W = B D⁻¹, with B = [[m02, m03], [m12, m13]].
    let w00 = m02 * e00 + m03 * e01;
    let w01 = m02 * e01 + m03 * e11;
    let w10 = m12 * e00 + m13 * e01;
    let w11 = m12 * e01 + m13 * e11;
    // Schur complement S = A - W Bᵀ over (theta1, theta2).
    let s00 = m00 - (w00 * m02 + w01 * m03);
    let s01 = m01 - (w00 * m12 + w01 * m13);
    let s11 = m11 - (w10 * m12 + w11 * m13);
    if !above(s11, tol) {
        return Err(refuse(1, s11));
    }
    let det_s = s00 * s11 - s01 * s01;
    if !above(det_s, tol * s11) {
        return Err(refuse(0, det_s / s11));
    }
    let inv_s = 1.0 / det_s;
    let r0 = b[0] - (w00 * b[2] + w01 * b[3]);
    let r1 = b[1] - (w10 * b[2] + w11 * b[3]);
    let x0 = (s11 * r0 - s01 * r1) * inv_s;
    let x1 = (s00 * r1 - s01 * r0) * inv_s;
    let x2 = e00 * b[2] + e01 * b[3] - (w00 * x0 + w10 * x1);
    let x3 = e01 * b[2] + e11 * b[3] - (w01 * x0 + w11 * x1);
    Ok([x0, x1, x2, x3])
}

/// Forward dynamics: `Theta'' = M⁻¹ (tau - V - G)` by a (block) Cholesky LDLᵀ solve.
///
/// Refuses non-finite `q`, `qd` or `tau` ([`DynamicsError::NonFinite`]) and a mass matrix that
/// is not positive definite ([`DynamicsError::NotPositiveDefinite`]).
#[inline]
pub fn forward_dynamics(
    m: &Model,
    q: &Vector4<f64>,
    qd: &Vector4<f64>,
    tau: &Vector4<f64>,
) -> Result<Vector4<f64>, DynamicsError> {
    check_finite("q", q)?;
    check_finite("qd", qd)?;
    check_finite("tau", tau)?;
    let (mut mm, mut v, mut g) = ([0.0; 10], [0.0; 4], [0.0; 4]);
    gen::terms(m, &trig(q), &arr(qd), &mut mm, &mut v, &mut g);
    let mut rhs = [0.0; NDOF];
    for i in 0..NDOF {
        rhs[i] = tau[i] - v[i] - g[i];
    }
    solve_mass(&mm, &rhs).map(Vector4::from)
}

/// Kinetic and potential energy; see [`Energy`] for the potential's reference.
pub fn energy(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Energy {
    let t = trig(q);
    let mut mm = [0.0; 10];
    gen::mass_matrix(m, &t, &mut mm);
    let kinetic = 0.5 * qd.dot(&(unpack(&mm) * qd));
    // The generated potential places the carriage's mass at its frame origin; add the constant
    // term of its centre-of-mass offset so that U = -g^T sum m_i p_ci exactly.
    let carriage = &m.bodies().carriage;
    let offset = -carriage.mass * m.gravity().dot(&carriage.com_vector());
    Energy {
        kinetic,
        potential: gen::potential_energy(m, &t) + offset,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn packed(a: &Matrix4<f64>) -> [f64; 10] {
        [
            a[(0, 0)],
            a[(0, 1)],
            a[(0, 2)],
            a[(0, 3)],
            a[(1, 1)],
            a[(1, 2)],
            a[(1, 3)],
            a[(2, 2)],
            a[(2, 3)],
            a[(3, 3)],
        ]
    }

    #[test]
    fn block_cholesky_solves_a_known_system() {
        // A = L D Lᵀ with L unit lower triangular, D positive: SPD with condition ~1e3.
        #[rustfmt::skip]
        let l = Matrix4::new(
            1.0, 0.0, 0.0, 0.0,
            0.5, 1.0, 0.0, 0.0,
            -0.25, 0.75, 1.0, 0.0,
            0.1, -0.3, 0.2, 1.0,
        );
        let d = Matrix4::from_diagonal(&Vector4::new(2.0, 0.5, 3.0, 0.01));
        let a = l * d * l.transpose();
        let x = Vector4::new(1.0, -2.0, 0.5, 4.0);
        let got = solve_mass(&packed(&a), &arr(&(a * x))).expect("positive definite");
        assert_relative_eq!(Vector4::from(got), x, epsilon = 1e-12);
    }

    #[test]
    fn block_cholesky_refuses_what_is_not_positive_definite() {
        let cases = [
            // (diagonal, coordinate whose pivot fails)
            ([1.0, 1.0, 1.0, -1.0], 3),
            ([1.0, 1.0, -1.0, 1.0], 2),
            ([1.0, -1.0, 1.0, 1.0], 1),
            ([-1.0, 1.0, 1.0, 1.0], 0),
            ([1.0, 1.0, 1e-15, 1.0], 2), // numerically singular
            ([1.0, 1.0, 1.0, f64::NAN], 3),
        ];
        for (diag, coordinate) in cases {
            let a = Matrix4::from_diagonal(&Vector4::from(diag));
            let err = solve_mass(&packed(&a), &[0.0; 4]).expect_err("refused");
            assert!(
                matches!(err, DynamicsError::NotPositiveDefinite { pivot, .. } if pivot == coordinate),
                "{diag:?}: {err:?}"
            );
        }
        // Indefinite through coupling, all diagonal entries positive: [[1, 2], [2, 1]] block.
        let mut a = Matrix4::identity();
        a[(0, 1)] = 2.0;
        a[(1, 0)] = 2.0;
        let err = solve_mass(&packed(&a), &[0.0; 4]).expect_err("indefinite");
        assert_eq!(
            err,
            DynamicsError::NotPositiveDefinite {
                pivot: 0,
                value: -3.0
            }
        );
    }

    #[test]
    fn forward_dynamics_refuses_non_finite_inputs() {
        let m = Model::default();
        let q = Vector4::new(0.3, 0.4, 0.5, 0.1);
        let mut tau = Vector4::zeros();
        tau[2] = f64::NAN;
        let err = forward_dynamics(&m, &q, &Vector4::zeros(), &tau).expect_err("NaN refused");
        assert!(matches!(
            err,
            DynamicsError::NonFinite {
                field: "tau",
                index: 2,
                ..
            }
        ));
        let mut qd = Vector4::zeros();
        qd[3] = f64::INFINITY;
        let err = forward_dynamics(&m, &q, &qd, &Vector4::zeros()).expect_err("inf refused");
        assert!(matches!(
            err,
            DynamicsError::NonFinite {
                field: "qd",
                index: 3,
                ..
            }
        ));
    }

    #[test]
    fn degenerate_point_mass_model_is_not_positive_definite() {
        // Point masses on the turntable axis, arm straight up: nothing resists theta1.
        let mut p = crate::ModelParams::default();
        p.bodies.turntable = crate::RigidBody::point(0.4, [0.0, 0.0, -0.05]);
        p.bodies.upper_arm = crate::RigidBody::point(0.1, [0.075, 0.0, 0.0]);
        p.bodies.forearm = crate::RigidBody::point(0.1, [0.08, 0.0, 0.0]);
        let m = Model::new(p).expect("valid model");
        let q = Vector4::new(0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let err =
            forward_dynamics(&m, &q, &Vector4::zeros(), &Vector4::zeros()).expect_err("singular M");
        assert!(
            matches!(err, DynamicsError::NotPositiveDefinite { pivot: 0, .. }),
            "{err:?}"
        );
    }

    #[test]
    fn track_row_of_gravity_is_minus_total_weight_along_y() {
        let p = crate::ModelParams {
            gravity: [0.0, -2.0, -9.81],
            ..Default::default()
        };
        let m = Model::new(p).expect("valid");
        let g = gravity_terms(&m, &Vector4::new(0.7, 0.2, 0.9, 0.3));
        assert_relative_eq!(g[3], 2.0 * m.total_mass(), epsilon = 1e-12);
    }

    #[test]
    fn potential_reference_is_the_frame_0_origin() {
        // U = -g^T (total mass x centre of mass); the carriage's COM offset included.
        let m = Model::default();
        let q = Vector4::new(0.0, 0.0, 0.0, 0.0);
        let e = energy(&m, &q, &Vector4::zeros());
        let b = m.bodies();
        let g = 9.81;
        // Heights of the COMs at q = 0 (arm stretched along x1, z of frames 2/3 horizontal).
        let d1 = m.geometry().d1;
        let expect = g
            * (b.carriage.mass * b.carriage.com[2]
                + b.turntable.mass * (d1 + b.turntable.com[2])
                + b.upper_arm.mass * (d1 + b.upper_arm.com[1])
                + b.forearm.mass * (d1 + b.forearm.com[1]));
        assert_relative_eq!(e.potential, expect, epsilon = 1e-12);
        assert_eq!(e.kinetic, 0.0);
    }
}
