//! The chain's dynamics (`wmra_model::chain::dynamics`, the arm on a moving base reduced by the
//! track's map) against the independent Newton-Euler of the same chain
//! (`wmra_model::chain::rnea`), against mechanics (energy, power), and against the 4-DOF closed
//! forms on the straight track.

mod common;

use common::{random_model, rel, rng};
use nalgebra::{Vector4, Vector5};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use rand::Rng;
use wmra_model::chain::dynamics::{self as cd, Matrix5};
use wmra_model::chain::integrator::{rk4_step, ChainState};
use wmra_model::chain::{rnea, Chain, ChainConfig, Rail, RailConfig, S, Z_B};
use wmra_model::model::ModelConfig;
use wmra_model::track::{SegmentConfig, Track, TrackConfig};
use wmra_model::{dynamics, Model, Range};

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0xc4a1_2d0f),
        ..Config::default()
    }
}

fn track(kind: u8) -> TrackConfig {
    match kind % 4 {
        0 => Track::around_the_chair(),
        // A straight track off the origin, at 30 degrees.
        1 => TrackConfig {
            segment: vec![SegmentConfig::Line {
                from: [0.1, -0.2],
                to: [0.1 + 0.5 * 0.5, -0.2 + 0.5 * 0.75f64.sqrt()],
            }],
        },
        // Clockwise arc then a line (right turn).
        2 => TrackConfig {
            segment: vec![
                SegmentConfig::Arc {
                    center: [0.3, 0.0],
                    radius: 0.3,
                    from_deg: 180.0,
                    sweep_deg: -120.0,
                },
                SegmentConfig::Line {
                    from: [0.3 + 0.3 * 0.5, 0.3 * 0.75f64.sqrt()],
                    to: [
                        0.45 + 0.4 * 0.75f64.sqrt(),
                        0.3 * 0.75f64.sqrt() - 0.4 * 0.5,
                    ],
                },
            ],
        },
        // A full circle, counter-clockwise.
        _ => TrackConfig {
            segment: vec![SegmentConfig::Arc {
                center: [-0.2, 0.0],
                radius: 0.2,
                from_deg: 0.0,
                sweep_deg: 360.0,
            }],
        },
    }
}

/// A chain over a random model (tilted gravity, payload sometimes) or the default model, on
/// one of the tracks, with or without a rail.
fn chain(model_seed: u64, kind: u8, rail: bool, default_model: bool) -> Chain {
    let c = Chain::new(ChainConfig {
        model: ModelConfig::default(),
        track: Some(track(kind)),
        rail: rail.then_some(RailConfig {
            z_m: [-0.4, 0.3],
            velocity: None,
            effort: None,
            slider: None,
        }),
    })
    .expect("valid chain");
    if default_model {
        return c;
    }
    let m = random_model(model_seed, model_seed.is_multiple_of(2));
    let c = c.with_model(&m).expect("valid");
    match c.rail() {
        Some(r) => {
            let mut r = *r;
            r.slider = common::random_body(&mut rng(model_seed ^ 0x51));
            c.with_rail(Some(r))
        }
        None => c,
    }
}

fn state(c: &Chain, seed: u64) -> (Vector5<f64>, Vector5<f64>, Vector5<f64>) {
    let mut r = rng(seed);
    let pi = std::f64::consts::PI;
    let len = c.position_limits()[S].max;
    let mut q = Vector5::new(
        r.random_range(-pi..pi),
        r.random_range(-pi..pi),
        r.random_range(-pi..pi),
        r.random_range(-0.1..len + 0.1),
        r.random_range(-0.5..0.5),
    );
    let mut qd = Vector5::from_fn(|_, _| r.random_range(-3.0..3.0));
    let mut qdd = Vector5::from_fn(|_, _| r.random_range(-10.0..10.0));
    if c.dof() == 4 {
        q[Z_B] = 0.0;
        qd[Z_B] = 0.0;
        qdd[Z_B] = 0.0;
    }
    (q, qd, qdd)
}

proptest! {
    #![proptest_config(config(384))]

    #[test]
    fn chain_dynamics_agrees_with_newton_euler(
        ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..4, rail in any::<bool>(), dflt in any::<bool>()
    ) {
        let c = chain(ms, kind, rail, dflt);
        let (q, qd, qdd) = state(&c, ss);
        let t = cd::terms(&c, &q, &qd);
        let e_m = rel(&t.mass_matrix, &rnea::mass_matrix(&c, &q), 1e-300);
        let e_v = rel(&t.velocity, &rnea::velocity_terms(&c, &q, &qd), 1e-300);
        let e_g = rel(&t.gravity, &rnea::gravity_terms(&c, &q), 1e-300);
        let tau = cd::inverse_dynamics(&c, &q, &qd, &qdd);
        let e_tau = rel(&tau, &rnea::inverse_dynamics(&c, &q, &qd, &qdd), 1e-300);
        prop_assert!(e_m < 1e-10, "M: {e_m:e}");
        prop_assert!(e_v < 1e-10, "V: {e_v:e}");
        prop_assert!(e_g < 1e-10, "G: {e_g:e}");
        prop_assert!(e_tau < 1e-10, "tau: {e_tau:e}");
        // Not vacuous on arcs: the centripetal coupling is there (V_s depends on s'^2 kappa).
        prop_assert!(cd::mass_matrix(&c, &q) == t.mass_matrix);
        prop_assert!(cd::velocity_terms(&c, &q, &qd) == t.velocity);
        prop_assert!(cd::gravity_terms(&c, &q) == t.gravity);
    }

    #[test]
    fn chain_mass_matrix_is_symmetric_positive_definite(
        ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..4, rail in any::<bool>(), dflt in any::<bool>()
    ) {
        let c = chain(ms, kind, rail, dflt);
        let (q, _, _) = state(&c, ss);
        let m = cd::mass_matrix(&c, &q);
        prop_assert_eq!(m, m.transpose());
        let n = c.dof();
        let block = m.view((0, 0), (n, n)).into_owned();
        let eig = block.clone().symmetric_eigen().eigenvalues;
        prop_assert!(eig.min() > 0.0, "eigenvalues {eig}");
        prop_assert!(nalgebra::Cholesky::new(block).is_some());
        if n == 5 {
            // The rail carries the slider and the arm.
            let sl = c.rail().map_or(0.0, |r| r.slider.mass);
            let arm = c.total_mass() - c.model().bodies().carriage.mass - sl;
            prop_assert!((m[(Z_B, Z_B)] - arm - sl).abs() < 1e-14 * m[(Z_B, Z_B)]);
        } else {
            prop_assert!(m.row(Z_B).iter().all(|x| *x == 0.0));
        }
    }

    #[test]
    fn chain_energies_agree_with_newton_euler_bodies(
        ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..4, rail in any::<bool>(), dflt in any::<bool>()
    ) {
        let c = chain(ms, kind, rail, dflt);
        let (q, qd, _) = state(&c, ss);
        let a = cd::energy(&c, &q, &qd);
        let b = rnea::energy(&c, &q, &qd);
        prop_assert!((a.kinetic - b.kinetic).abs() <= 1e-12 * b.kinetic.abs().max(1e-9), "{a:?} {b:?}");
        prop_assert!((a.potential - b.potential).abs() <= 1e-12 * (b.potential.abs() + 1.0), "{a:?} {b:?}");
    }

    #[test]
    fn chain_power_balance_holds_pointwise(
        ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..4, rail in any::<bool>()
    ) {
        // d(K + U)/dt along (qd, qdd) = qd · tau, inside one piece.
        let c = chain(ms, kind, rail, false);
        let (q, qd, qdd) = state(&c, ss);
        let eps = 1e-5;
        let piece = |s: f64| c.track().piece_index(s);
        prop_assume!(piece(q[S] - 3.0 * eps * 3.0) == piece(q[S] + 3.0 * eps * 3.0));
        let tau = cd::inverse_dynamics(&c, &q, &qd, &qdd);
        let power = qd.dot(&tau);
        let ep = cd::energy(&c, &(q + qd * eps), &(qd + qdd * eps)).total();
        let em = cd::energy(&c, &(q - qd * eps), &(qd - qdd * eps)).total();
        let de = (ep - em) / (2.0 * eps);
        let scale = qd.norm() * tau.norm() + 1e-9;
        prop_assert!((de - power).abs() <= 1e-6 * scale, "dE/dt {de:e} vs power {power:e}");
    }

    #[test]
    fn chain_forward_inverts_inverse_dynamics(
        ms in any::<u64>(), ss in any::<u64>(), kind in 0u8..4, rail in any::<bool>(), dflt in any::<bool>()
    ) {
        let c = chain(ms, kind, rail, dflt);
        let (q, qd, qdd) = state(&c, ss);
        let tau = cd::inverse_dynamics(&c, &q, &qd, &qdd);
        let back = cd::forward_dynamics(&c, &q, &qd, &tau).expect("positive definite");
        let n = c.dof();
        let m = cd::mass_matrix(&c, &q).view((0, 0), (n, n)).into_owned();
        let eig = m.symmetric_eigen().eigenvalues;
        let cond = eig.max() / eig.min();
        prop_assert!(rel(&back, &qdd, 1e-300) <= 1e-13 * cond.max(1.0), "{back} vs {qdd}");
    }

    #[test]
    fn straight_track_general_code_equals_the_closed_form(ms in any::<u64>(), ss in any::<u64>()) {
        // The general path on a straight track along +y0 that is *not* recognised as the 4-DOF
        // model (it starts at s = 0 a tiny bit off the origin, then we shift the state back),
        // against the 4-DOF closed form, to rounding.
        let m = random_model(ms, ms.is_multiple_of(2));
        let c = Chain::new(ChainConfig {
            model: ModelConfig::default(),
            track: Some(TrackConfig { segment: vec![SegmentConfig::Line { from: [0.0, -1.0], to: [0.0, 2.0] }] }),
            rail: None,
        }).expect("valid").with_model(&m).expect("valid");
        prop_assert!(!c.is_straight());
        let (q4, qd4, qdd4) = common::random_state(&mut rng(ss));
        let q = Vector5::new(q4[0], q4[1], q4[2], q4[3] + 1.0, 0.0);
        let qd = Vector5::new(qd4[0], qd4[1], qd4[2], qd4[3], 0.0);
        let qdd = Vector5::new(qdd4[0], qdd4[1], qdd4[2], qdd4[3], 0.0);
        let t = cd::terms(&c, &q, &qd);
        let closed = dynamics::terms(&m, &q4, &qd4);
        let m4 = t.mass_matrix.fixed_view::<4, 4>(0, 0).into_owned();
        prop_assert!(rel(&m4, &closed.mass_matrix, 1e-300) < 1e-14, "M {:e}", rel(&m4, &closed.mass_matrix, 1e-300));
        let v4 = Vector4::new(t.velocity[0], t.velocity[1], t.velocity[2], t.velocity[3]);
        prop_assert!(rel(&v4, &closed.velocity, 1e-300) < 1e-13, "V {:e}", rel(&v4, &closed.velocity, 1e-300));
        let g4 = Vector4::new(t.gravity[0], t.gravity[1], t.gravity[2], t.gravity[3]);
        prop_assert!(rel(&g4, &closed.gravity, 1e-300) < 1e-14, "G {:e}", rel(&g4, &closed.gravity, 1e-300));
        let tau = cd::inverse_dynamics(&c, &q, &qd, &qdd);
        let tau4 = dynamics::inverse_dynamics(&m, &q4, &qd4, &qdd4);
        let tau_c = Vector4::new(tau[0], tau[1], tau[2], tau[3]);
        prop_assert!(rel(&tau_c, &tau4, 1e-300) < 1e-13);
    }

    #[test]
    fn straight_track_chain_is_the_closed_form_bit_for_bit(ms in any::<u64>(), ss in any::<u64>()) {
        let m = random_model(ms, ms.is_multiple_of(2));
        for c in [
            Chain::straight(m.clone()),
            Chain::new(ChainConfig {
                model: ModelConfig::default(),
                track: Some(TrackConfig { segment: vec![SegmentConfig::Line { from: [0.0, 0.0], to: [0.0, 0.54] }] }),
                rail: None,
            }).expect("valid").with_model(&m).expect("valid"),
        ] {
            prop_assert!(c.is_straight());
            let (q4, qd4, qdd4) = common::random_state(&mut rng(ss));
            let q = Vector5::new(q4[0], q4[1], q4[2], q4[3], 0.0);
            let qd = Vector5::new(qd4[0], qd4[1], qd4[2], qd4[3], 0.0);
            let qdd = Vector5::new(qdd4[0], qdd4[1], qdd4[2], qdd4[3], 0.0);
            let t = cd::terms(&c, &q, &qd);
            let closed = dynamics::terms(&m, &q4, &qd4);
            prop_assert_eq!(t.mass_matrix.fixed_view::<4, 4>(0, 0).into_owned(), closed.mass_matrix);
            prop_assert_eq!(cd::inverse_dynamics(&c, &q, &qd, &qdd).fixed_rows::<4>(0).into_owned(),
                dynamics::inverse_dynamics(&m, &q4, &qd4, &qdd4));
            let tau = dynamics::inverse_dynamics(&m, &q4, &qd4, &qdd4) * 0.1;
            let tau5 = Vector5::new(tau[0], tau[1], tau[2], tau[3], 0.0);
            prop_assert_eq!(cd::forward_dynamics(&c, &q, &qd, &tau5).map(|x| x.fixed_rows::<4>(0).into_owned()),
                dynamics::forward_dynamics(&m, &q4, &qd4, &tau));
            let s = rk4_step(&c, &ChainState { q, qd }, &tau5, 1e-3).expect("step");
            let s4 = wmra_model::integrator::rk4_step(&m, &wmra_model::integrator::State { q: q4, qd: qd4 }, &tau, 1e-3).expect("step");
            prop_assert_eq!(s.q.fixed_rows::<4>(0).into_owned(), s4.q);
            prop_assert_eq!(s.qd.fixed_rows::<4>(0).into_owned(), s4.qd);
            prop_assert_eq!(cd::energy(&c, &q, &qd), dynamics::energy(&m, &q4, &qd4));
        }
    }
}

#[test]
fn the_rail_lifts_the_whole_arm_and_the_arc_pulls_outward() {
    let c = chain(0, 0, true, true);
    let q = Vector5::new(0.5, 0.4, 0.8, 0.6, 0.1); // on the front-right corner arc
    let g = cd::gravity_terms(&c, &q);
    let slider = c.rail().map_or(0.0, |r| r.slider.mass);
    let lifted = c.total_mass() - c.model().bodies().carriage.mass;
    approx::assert_relative_eq!(g[Z_B], 9.81 * lifted, epsilon = 1e-12);
    assert!(slider > 0.0);
    // Vertical gravity and a level track: no gravity along s.
    approx::assert_abs_diff_eq!(g[S], 0.0, epsilon = 1e-12);
    // Moving along the arc at 1 m/s with the arm at rest: the arm's joints feel the turn.
    let v = cd::velocity_terms(&c, &q, &Vector5::new(0.0, 0.0, 0.0, 1.0, 0.0));
    assert!(v[0].abs() + v[1].abs() > 1e-4, "{v}");
    let straight = cd::velocity_terms(
        &c,
        &Vector5::new(0.5, 0.4, 0.8, 0.3, 0.1),
        &Vector5::new(0.0, 0.0, 0.0, 1.0, 0.0),
    );
    approx::assert_abs_diff_eq!(straight.norm(), 0.0, epsilon = 1e-15);
}

/// Energy of the free chain (tau = 0) on a full-circle track (no junction is crossed: the
/// track's curvature is constant), 10^6 RK4 steps of 1 ms; and with the rail, a 1 s throw up
/// the rail and back.
#[test]
fn chain_energy_drift_is_bounded() {
    let c = chain(0, 3, false, true);
    let mut s = ChainState {
        q: Vector5::new(0.3, 0.5, 0.9, 0.2, 0.0),
        qd: Vector5::new(2.0, -1.0, 1.5, 0.6, 0.0),
    };
    let e0 = cd::energy(&c, &s.q, &s.qd).total();
    let geo = c.model().geometry();
    let scale = c.total_mass() * 9.81 * (geo.a2 + geo.a3);
    let mut max_drift = 0.0f64;
    let mut travelled = 0.0f64;
    for k in 0..1_000_000 {
        let before = s.q[S];
        s = rk4_step(&c, &s, &Vector5::zeros(), 1e-3).expect("step");
        travelled += (s.q[S] - before).abs();
        if k % 1000 == 0 {
            max_drift = max_drift.max((cd::energy(&c, &s.q, &s.qd).total() - e0).abs());
        }
    }
    println!(
        "4 DOF, circle track: 1e6 steps at 1 ms, max |dE| = {max_drift:.3e} J = {:.3e} of m g (a2 + a3), carriage travelled {travelled:.1} m",
        max_drift / scale
    );
    assert!(max_drift < 5e-5 * scale, "drift {max_drift:e} J");
    assert!(
        travelled > 1.0,
        "the carriage moved round the arc: {travelled} m"
    );

    let c = chain(0, 3, true, true);
    let mut s = ChainState {
        q: Vector5::new(0.3, 0.5, 0.9, 0.2, 0.0),
        qd: Vector5::new(2.0, -1.0, 1.5, 0.6, 4.9),
    };
    let e0 = cd::energy(&c, &s.q, &s.qd);
    let mut max_drift = 0.0f64;
    let mut top = 0.0f64;
    for _ in 0..1000 {
        s = rk4_step(&c, &s, &Vector5::zeros(), 1e-3).expect("step");
        top = top.max(s.q[Z_B]);
        max_drift = max_drift.max((cd::energy(&c, &s.q, &s.qd).total() - e0.total()).abs());
    }
    println!("5 DOF, 1 s throw up the rail (top {top:.3} m): max |dE| = {max_drift:.3e} J of {:.3} J kinetic", e0.kinetic);
    assert!(top > 0.5, "the rail moved: {top}");
    assert!(max_drift < 1e-6 * e0.kinetic, "drift {max_drift:e} J");
}

#[test]
fn a_chain_without_a_rail_ignores_slot_4() {
    let c = chain(0, 0, false, true);
    let q = Vector5::new(0.3, 0.5, 0.9, 0.7, 0.0);
    let mut q_junk = q;
    q_junk[Z_B] = 3.0;
    assert_eq!(c.tool_position(&q), c.tool_position(&q_junk));
    let a = cd::forward_dynamics(&c, &q, &Vector5::zeros(), &Vector5::zeros()).expect("ok");
    assert_eq!(a[Z_B], 0.0);
    let _ = (
        Rail::new(Range::new(0.0, 1.0)),
        Matrix5::zeros(),
        Model::default(),
    );
}
