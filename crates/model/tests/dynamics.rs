//! Properties of the closed-form dynamics (`wmra_model::dynamics`), checked against the
//! independent Newton-Euler formulation (`wmra_model::chain::rnea`, on the straight chain of
//! the same model) and against mechanics.

mod common;

use common::{random_model, random_state, rel, rng};
use nalgebra::{Matrix4, Vector4};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use wmra_model::{dynamics, Model};

/// The chain's Newton-Euler on the straight chain of a 4-DOF model, in 4-DOF terms.
mod rnea {
    use nalgebra::{Matrix4, Vector4, Vector5};
    use wmra_model::chain::{rnea, Chain};
    use wmra_model::dynamics::Energy;
    use wmra_model::Model;

    fn chain(m: &Model) -> Chain {
        Chain::straight(m.clone())
    }
    fn v5(v: &Vector4<f64>) -> Vector5<f64> {
        Vector5::new(v[0], v[1], v[2], v[3], 0.0)
    }
    fn v4(v: &Vector5<f64>) -> Vector4<f64> {
        Vector4::new(v[0], v[1], v[2], v[3])
    }
    pub fn mass_matrix(m: &Model, q: &Vector4<f64>) -> Matrix4<f64> {
        rnea::mass_matrix(&chain(m), &v5(q))
            .fixed_view::<4, 4>(0, 0)
            .into_owned()
    }
    pub fn velocity_terms(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Vector4<f64> {
        v4(&rnea::velocity_terms(&chain(m), &v5(q), &v5(qd)))
    }
    pub fn gravity_terms(m: &Model, q: &Vector4<f64>) -> Vector4<f64> {
        v4(&rnea::gravity_terms(&chain(m), &v5(q)))
    }
    pub fn inverse_dynamics(
        m: &Model,
        q: &Vector4<f64>,
        qd: &Vector4<f64>,
        qdd: &Vector4<f64>,
    ) -> Vector4<f64> {
        v4(&rnea::inverse_dynamics(
            &chain(m),
            &v5(q),
            &v5(qd),
            &v5(qdd),
        ))
    }
    pub fn energy(m: &Model, q: &Vector4<f64>, qd: &Vector4<f64>) -> Energy {
        rnea::energy(&chain(m), &v5(q), &v5(qd))
    }
}

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(0x5eed_0d1a_u64),
        ..Config::default()
    }
}

/// A random model (half of them with a payload) or the default model, and a random state.
fn setup(
    model_seed: u64,
    state_seed: u64,
    kind: u8,
) -> (Model, Vector4<f64>, Vector4<f64>, Vector4<f64>) {
    let m = match kind % 3 {
        0 => random_model(model_seed, false),
        1 => random_model(model_seed, true),
        _ => common::payload_model(),
    };
    let (q, qd, qdd) = random_state(&mut rng(state_seed));
    (m, q, qd, qdd)
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn closed_form_agrees_with_newton_euler(ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..3) {
        let (m, q, qd, qdd) = setup(ms, ss, kind);
        let t = dynamics::terms(&m, &q, &qd);
        let e_m = rel(&t.mass_matrix, &rnea::mass_matrix(&m, &q), 1e-300);
        let e_v = rel(&t.velocity, &rnea::velocity_terms(&m, &q, &qd), 1e-300);
        let e_g = rel(&t.gravity, &rnea::gravity_terms(&m, &q), 1e-300);
        let tau = dynamics::inverse_dynamics(&m, &q, &qd, &qdd);
        let e_tau = rel(&tau, &rnea::inverse_dynamics(&m, &q, &qd, &qdd), 1e-300);
        prop_assert!(e_m < 1e-10, "M: {e_m:e}");
        prop_assert!(e_v < 1e-10, "V: {e_v:e}");
        prop_assert!(e_g < 1e-10, "G: {e_g:e}");
        prop_assert!(e_tau < 1e-10, "tau: {e_tau:e}");
        // The single-purpose functions agree with `terms` and the fused inverse dynamics.
        // (Separately generated code rounds differently: compare to a few ulps.)
        prop_assert!(rel(&dynamics::mass_matrix(&m, &q), &t.mass_matrix, 1e-300) < 1e-13);
        prop_assert!(rel(&dynamics::velocity_terms(&m, &q, &qd), &t.velocity, 1e-300) < 1e-13);
        prop_assert!(rel(&dynamics::gravity_terms(&m, &q), &t.gravity, 1e-300) < 1e-13);
        let unfused = t.mass_matrix * qdd + t.velocity + t.gravity;
        prop_assert!(rel(&tau, &unfused, 1e-300) < 1e-12);
        // V = C qd.
        let c = dynamics::coriolis_matrix(&m, &q, &qd);
        prop_assert!(rel(&(c * qd), &t.velocity, 1e-300) < 1e-12);
    }

    #[test]
    fn energies_agree_with_newton_euler_bodies(ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..3) {
        let (m, q, qd, _) = setup(ms, ss, kind);
        let a = dynamics::energy(&m, &q, &qd);
        let b = rnea::energy(&m, &q, &qd);
        prop_assert!((a.kinetic - b.kinetic).abs() <= 1e-12 * b.kinetic.abs().max(1e-9));
        prop_assert!((a.potential - b.potential).abs() <= 1e-12 * (b.potential.abs() + 1.0));
        prop_assert!((a.total() - (a.kinetic + a.potential)).abs() == 0.0);
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..3) {
        let (m, q, _, _) = setup(ms, ss, kind);
        let mm = dynamics::mass_matrix(&m, &q);
        prop_assert_eq!(mm, mm.transpose());
        // The independent one is symmetric to rounding.
        let r = rnea::mass_matrix(&m, &q);
        prop_assert!(rel(&r, &r.transpose(), 1e-300) < 1e-13);
        let eig = mm.symmetric_eigen().eigenvalues;
        prop_assert!(eig.min() > 0.0, "eigenvalues {eig}");
        prop_assert!(nalgebra::Cholesky::new(mm).is_some());
        // The track entry is the total moving mass.
        prop_assert!((mm[(3, 3)] - m.total_mass()).abs() < 1e-14 * m.total_mass());
    }

    #[test]
    fn mdot_minus_two_c_is_skew_symmetric(ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..3) {
        let (m, q, qd, _) = setup(ms, ss, kind);
        // M-dot along the motion by central differences: M(q + e qd) - M(q - e qd) / 2e.
        let eps = 1e-5;
        let mdot = (dynamics::mass_matrix(&m, &(q + qd * eps))
            - dynamics::mass_matrix(&m, &(q - qd * eps)))
            / (2.0 * eps);
        let c = dynamics::coriolis_matrix(&m, &q, &qd);
        let n = mdot - c * 2.0;
        let sym = (n + n.transpose()) * 0.5;
        let scale = mdot.norm() + c.norm();
        prop_assert!(sym.norm() <= 1e-7 * scale, "|sym(Mdot - 2C)| = {:e}, scale {scale:e}", sym.norm());
        // Not vacuous: C itself is not skew, and M-dot - C is not.
        let mc = mdot - c;
        prop_assert!(((mc + mc.transpose()) * 0.5).norm() > 1e-3 * scale || scale < 1e-9);
    }

    #[test]
    fn power_balance_holds_pointwise(ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..3) {
        // d(K + U)/dt along (qd, qdd) equals the power qd^T tau of tau = M qdd + V + G.
        let (m, q, qd, qdd) = setup(ms, ss, kind);
        let tau = dynamics::inverse_dynamics(&m, &q, &qd, &qdd);
        let power = qd.dot(&tau);
        let eps = 1e-5;
        let e_plus = dynamics::energy(&m, &(q + qd * eps), &(qd + qdd * eps)).total();
        let e_minus = dynamics::energy(&m, &(q - qd * eps), &(qd - qdd * eps)).total();
        let de_dt = (e_plus - e_minus) / (2.0 * eps);
        // Scale of the terms that cancel: |qd| |tau| and the rates of K and U separately.
        let scale = qd.norm() * tau.norm() + 1e-9;
        prop_assert!((de_dt - power).abs() <= 1e-6 * scale, "dE/dt {de_dt:e} vs power {power:e}");
    }

    #[test]
    fn forward_inverts_inverse_dynamics(ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..3) {
        let (m, q, qd, qdd) = setup(ms, ss, kind);
        let tau = dynamics::inverse_dynamics(&m, &q, &qd, &qdd);
        let back = dynamics::forward_dynamics(&m, &q, &qd, &tau).expect("positive definite");
        // Relative to the condition number of M: its eigenvalues span kg·m² and kg.
        let eig = dynamics::mass_matrix(&m, &q).symmetric_eigen().eigenvalues;
        let cond = eig.max() / eig.min();
        prop_assert!(rel(&back, &qdd, 1e-300) <= 1e-15 * cond.max(1.0) * 100.0,
            "rel {:e}, cond {cond:e}", rel(&back, &qdd, 1e-300));
        // And the other way round.
        let tau2 = dynamics::inverse_dynamics(&m, &q, &qd, &back);
        prop_assert!(rel(&tau2, &tau, 1e-300) < 1e-12);
    }
}

#[test]
fn paper_geometry_static_holding_torques_are_plausible() {
    // Arm stretched horizontally along x0 (theta2 = theta3 = 0): the shoulder holds both links,
    // the elbow the forearm; theta1 and the track feel nothing under vertical gravity.
    let m = Model::default();
    let g = dynamics::gravity_terms(&m, &Vector4::zeros());
    let b = m.bodies();
    let a2 = m.geometry().a2;
    let w = 9.81;
    let elbow = b.forearm.mass * w * b.forearm.com[0];
    let shoulder =
        b.upper_arm.mass * w * b.upper_arm.com[0] + b.forearm.mass * w * (a2 + b.forearm.com[0]);
    approx::assert_relative_eq!(g[2], elbow, epsilon = 1e-12);
    approx::assert_relative_eq!(g[1], shoulder, epsilon = 1e-12);
    approx::assert_relative_eq!(g[0], 0.0, epsilon = 1e-12);
    approx::assert_relative_eq!(g[3], 0.0, epsilon = 1e-12);
    // Lifting (theta2 increasing) against gravity needs positive torque: z2 = -y1 and at
    // theta1 = 0 raising the arm is a rotation about -y0, i.e. x0 towards +z0.
    assert!(g[1] > 0.0);
}

#[test]
fn mass_matrix_entries_have_the_expected_physical_values() {
    // Default model at theta1 = 0, arm horizontal: M33 is the total mass, M22 the forearm's
    // inertia about the elbow axis (z3), which the COM inertia plus m c^2 gives directly.
    let m = Model::default();
    let mm: Matrix4<f64> = dynamics::mass_matrix(&m, &Vector4::zeros());
    let f = m.bodies().forearm;
    let about_elbow = f.inertia[2] + f.mass * (f.com[0].powi(2) + f.com[1].powi(2));
    approx::assert_relative_eq!(mm[(2, 2)], about_elbow, epsilon = 1e-15);
    approx::assert_relative_eq!(mm[(3, 3)], m.total_mass(), epsilon = 1e-15);
}
