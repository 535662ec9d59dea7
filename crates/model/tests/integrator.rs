//! The RK4 integrator and the plant's end stops.

mod common;

use nalgebra::Vector4;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use wmra_model::dynamics::{self, DynamicsError};
use wmra_model::integrator::{end_stop_forces, plant_step, rk4, rk4_step, EndStops, State};
use wmra_model::{Model, THETA2, THETA3, Y_B};

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(0x0e4d_5709_u64),
        ..Config::default()
    }
}

fn integrate(m: &Model, s0: &State, tau: &Vector4<f64>, dt: f64, t_end: f64) -> State {
    let n = (t_end / dt).round() as usize;
    let mut s = *s0;
    for _ in 0..n {
        s = rk4_step(m, &s, tau, dt).expect("step");
    }
    s
}

fn state_error(a: &State, b: &State) -> f64 {
    (a.q - b.q).norm().max((a.qd - b.qd).norm())
}

#[test]
fn rk4_is_fourth_order_on_the_arm() {
    let m = Model::default();
    let s0 = State {
        q: Vector4::new(0.3, 0.5, 0.8, 0.1),
        qd: Vector4::new(1.0, -0.5, 0.7, 0.2),
    };
    let tau = dynamics::gravity_terms(&m, &s0.q) + Vector4::new(0.002, 0.01, 0.005, 0.5);
    let t_end = 0.5;
    let reference = integrate(&m, &s0, &tau, 1e-5, t_end);
    let dts = [0.004, 0.002, 0.001];
    let errs: Vec<f64> = dts
        .iter()
        .map(|dt| state_error(&integrate(&m, &s0, &tau, *dt, t_end), &reference))
        .collect();
    let r1 = errs[0] / errs[1];
    let r2 = errs[1] / errs[2];
    println!("RK4 errors {errs:?}, ratios {r1:.2} {r2:.2}");
    assert!((12.0..=20.0).contains(&r1), "ratio {r1} (errors {errs:?})");
    assert!((12.0..=20.0).contains(&r2), "ratio {r2} (errors {errs:?})");
    // The reference itself is far more accurate than the coarsest run.
    assert!(
        errs[2] > 1e3 * 1e-13,
        "errors too small to measure: {errs:?}"
    );
}

#[test]
fn rk4_matches_the_exact_harmonic_oscillator() {
    // q'' = -w^2 q, one coordinate per column of a 4-vector, different frequencies.
    let w = Vector4::new(1.0, 2.0, 3.0, 0.5);
    let s0 = State {
        q: Vector4::new(1.0, 0.0, 0.5, -1.0),
        qd: Vector4::new(0.0, 1.0, 0.0, 0.3),
    };
    let exact = |t: f64| -> State {
        State {
            q: Vector4::from_fn(|i, _| {
                s0.q[i] * (w[i] * t).cos() + s0.qd[i] / w[i] * (w[i] * t).sin()
            }),
            qd: Vector4::from_fn(|i, _| {
                -s0.q[i] * w[i] * (w[i] * t).sin() + s0.qd[i] * (w[i] * t).cos()
            }),
        }
    };
    let run = |dt: f64| {
        let mut s = s0;
        for _ in 0..(2.0 / dt).round() as usize {
            s = rk4(&s, dt, |x| {
                Ok::<_, ()>(-x.q.component_mul(&w).component_mul(&w))
            })
            .expect("no error");
        }
        state_error(&s, &exact(2.0))
    };
    let (e1, e2) = (run(0.02), run(0.01));
    assert!(e1 < 1e-5, "{e1}");
    assert!((14.0..=18.0).contains(&(e1 / e2)), "ratio {}", e1 / e2);
}

#[test]
fn rk4_propagates_an_error_from_any_stage() {
    let s = State::at_rest(Vector4::zeros());
    let mut calls = 0;
    let r = rk4(&s, 0.1, |_| {
        calls += 1;
        if calls == 3 {
            Err("stage 3")
        } else {
            Ok(Vector4::zeros())
        }
    });
    assert_eq!(r, Err("stage 3"));
    assert_eq!(calls, 3);
    let bad = rk4_step(
        &Model::default(),
        &s,
        &Vector4::new(0.0, f64::NAN, 0.0, 0.0),
        1e-3,
    );
    assert!(matches!(
        bad,
        Err(DynamicsError::NonFinite {
            field: "tau",
            index: 1,
            ..
        })
    ));
    let bad_dt = rk4_step(&Model::default(), &s, &Vector4::zeros(), f64::NAN);
    assert!(matches!(
        bad_dt,
        Err(DynamicsError::NonFinite { field: "dt", .. })
    ));
}

/// The one long run: 10^6 RK4 steps of 1 ms (1000 s) of the free arm (tau = 0, no stops)
/// swinging under gravity with theta1 and the track moving too.
#[test]
fn energy_drift_over_a_million_steps_is_bounded() {
    let m = Model::default();
    let mut s = State {
        q: Vector4::new(0.0, 0.3, 0.5, 0.0),
        qd: Vector4::new(1.0, 0.0, 0.0, 0.1),
    };
    let tau = Vector4::zeros();
    let e0 = dynamics::energy(&m, &s.q, &s.qd);
    // Scale: the energy the arm trades between K and U (its weight times its reach).
    let reach = m.geometry().a2 + m.geometry().a3;
    let scale = m.total_mass() * 9.81 * reach;
    let (mut max_drift, mut max_kinetic) = (0.0_f64, 0.0_f64);
    for k in 0..1_000_000 {
        s = rk4_step(&m, &s, &tau, 1e-3).expect("step");
        if k % 100 == 0 {
            let e = dynamics::energy(&m, &s.q, &s.qd);
            max_drift = max_drift.max((e.total() - e0.total()).abs());
            max_kinetic = max_kinetic.max(e.kinetic);
        }
    }
    let e_end = dynamics::energy(&m, &s.q, &s.qd).total();
    println!(
        "energy drift over 1e6 steps at 1 ms: max |dE| = {max_drift:.3e} J, final dE = {:.3e} J, \
         relative to m g L = {scale:.3} J: {:.3e}; max kinetic {max_kinetic:.3} J",
        e_end - e0.total(),
        max_drift / scale
    );
    // Not vacuous: the arm really moved and traded energy.
    assert!(max_kinetic > 0.1 * scale, "max kinetic {max_kinetic}");
    // Measured: 1.6e-5 to 1.8e-5 J (4.4e-6 to 5.0e-6 m g L; the motion is chaotic, so the
    // figure moves with rounding). RK4 loses energy slowly and steadily; bound it with a 10x
    // margin.
    assert!(
        max_drift < 5e-5 * scale,
        "drift {max_drift:e} J vs scale {scale} J"
    );
}

#[test]
fn plant_step_without_contact_is_rk4_substeps() {
    let m = Model::default();
    let stops = EndStops::default();
    let s = State {
        q: Vector4::new(1.0, 0.5, 1.0, 0.2),
        qd: Vector4::new(0.1, -0.2, 0.3, 0.05),
    };
    let tau = Vector4::new(0.1, 0.5, 0.1, 1.0);
    // Bit-identical: the stop forces are exactly zero inside the limits.
    let one = plant_step(&m, &stops, &s, &tau, 1e-3, 1).expect("step");
    assert_eq!(one, rk4_step(&m, &s, &tau, 1e-3).expect("step"));
    let four = plant_step(&m, &stops, &s, &tau, 1e-3, 4).expect("step");
    let mut x = s;
    for _ in 0..4 {
        x = rk4_step(&m, &x, &tau, 0.25e-3).expect("step");
    }
    assert_eq!(four, x);
    assert_eq!(
        plant_step(&m, &stops, &s, &tau, 1e-3, 0).expect("step"),
        one
    );
}

/// Start coordinate `i` at rest exactly at its upper limit, push it into the stop with `push`
/// for 0.5 s, then release it (only the static holding torques) for 0.2 s; return (deepest
/// penetration, speed of coordinate i when it first came back inside the limit, final state).
fn press_and_release(i: usize, push: f64, substeps: u32) -> (f64, Option<f64>, State) {
    let m = Model::default();
    let stops = EndStops::default();
    let max = m.limits().position[i].max;
    let mut q = Vector4::new(1.0, 0.5, 1.0, 0.2);
    q[i] = max;
    let mut s = State::at_rest(q);
    // Hold every joint against gravity with its static torque at the start.
    let hold = dynamics::gravity_terms(&m, &q);
    let mut tau = hold;
    tau[i] += push;
    let mut deepest = f64::NEG_INFINITY;
    for _ in 0..500 {
        s = plant_step(&m, &stops, &s, &tau, 1e-3, substeps).expect("step");
        deepest = deepest.max(s.q[i] - max);
    }
    let mut exit_speed = None;
    for _ in 0..200 {
        s = plant_step(&m, &stops, &s, &hold, 1e-3, substeps).expect("step");
        if exit_speed.is_none() && s.q[i] < max {
            exit_speed = Some(s.qd[i]);
        }
    }
    (deepest, exit_speed, s)
}

#[test]
fn a_joint_driven_past_its_limit_is_pushed_back() {
    let m = Model::default();
    let stops = EndStops::default();
    for (i, push) in [(THETA2, 5.0), (THETA3, 5.0), (Y_B, 50.0)] {
        let (deepest, exit_speed, s) = press_and_release(i, push, 4);
        let max = m.limits().position[i].max;
        // It went past the limit, but only by about the static deflection push / k (a step
        // response with a damping ratio of about 0.5 overshoots it by less than a half).
        let static_deflection = push / stops.stiffness[i];
        assert!(
            deepest > 0.5 * static_deflection,
            "coordinate {i}: deepest {deepest}"
        );
        assert!(
            deepest < 2.0 * static_deflection,
            "coordinate {i}: deepest {deepest} vs static {static_deflection}"
        );
        // Released, the stop pushed it back into the range, moving inward.
        let v = exit_speed.unwrap_or_else(|| panic!("coordinate {i} stuck at {}", s.q[i]));
        assert!(v < 0.0, "coordinate {i} came back with speed {v}");
        assert!(
            s.q[i] < max,
            "coordinate {i} at {} > {max} at the end",
            s.q[i]
        );
        assert!(s.q.iter().chain(s.qd.iter()).all(|x| x.is_finite()));
    }
}

#[test]
fn end_stops_are_stable_without_substeps_and_accurate_with_four() {
    for (i, push) in [(THETA2, 10.0), (THETA3, 5.0), (Y_B, 50.0)] {
        let (d1, _, s1) = press_and_release(i, push, 1);
        let (d4, _, s4) = press_and_release(i, push, 4);
        let (d64, _, s64) = press_and_release(i, push, 64);
        assert!(s1.q.iter().all(|x| x.is_finite()) && d1.is_finite());
        assert!(
            (d1 - d64).abs() < 0.1 * d64,
            "coordinate {i}: {d1} vs {d64}"
        );
        assert!(
            (d4 - d64).abs() < 0.01 * d64,
            "coordinate {i}: {d4} vs {d64}"
        );
        assert!(
            (s4.q - s64.q).norm() < 1e-2 * (1.0 + s64.q.norm()),
            "coordinate {i}"
        );
    }
}

#[test]
fn default_stops_are_within_the_rk4_budget_over_the_workspace() {
    // sqrt(k_i (M⁻¹)_ii) is the stop frequency of coordinate i; keep it <= 1100 rad/s so that
    // |λ| h <= 1.1 at h = 1 ms (RK4 stability limit ~2.6).
    let m = Model::default();
    let stops = EndStops::default();
    let lim = m.limits().position;
    let n = 12;
    let mut fastest = 0.0_f64;
    for a in 0..=n {
        for b in 0..=n {
            for c in 0..=n {
                let f = |i: usize, k: usize| lim[i].min + lim[i].span() * k as f64 / n as f64;
                let q = Vector4::new(f(0, a), f(1, b), f(2, c), 0.3);
                let inv = dynamics::mass_matrix(&m, &q)
                    .try_inverse()
                    .expect("invertible");
                for i in 0..4 {
                    fastest = fastest.max((stops.stiffness[i] * inv[(i, i)]).sqrt());
                }
            }
        }
    }
    assert!(fastest <= 1100.0, "fastest stop mode {fastest} rad/s");
    assert!(
        fastest >= 500.0,
        "stops softer than documented: {fastest} rad/s"
    );
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn end_stops_are_zero_inside_the_limits(
        u in prop::array::uniform4(0.0..=1.0f64),
        qd in prop::array::uniform4(-10.0..10.0f64),
    ) {
        let m = Model::default();
        let lim = m.limits().position;
        let q = Vector4::from_fn(|i, _| lim[i].min + lim[i].span() * u[i]);
        let f = end_stop_forces(&m, &EndStops::default(), &State { q, qd: Vector4::from(qd) });
        prop_assert_eq!(f, Vector4::zeros());
    }

    #[test]
    fn end_stops_push_back_and_never_pull(
        over in prop::array::uniform4(-0.2..0.2f64),
        qd in prop::array::uniform4(-10.0..10.0f64),
    ) {
        let m = Model::default();
        let lim = m.limits().position;
        // Outside by `over`: past max when positive, below min when negative.
        let q = Vector4::from_fn(|i, _| if over[i] >= 0.0 { lim[i].max + over[i] } else { lim[i].min + over[i] });
        let qd = Vector4::from(qd);
        let stops = EndStops::default();
        let f = end_stop_forces(&m, &stops, &State { q, qd });
        for i in 0..4 {
            if over[i] > 0.0 {
                prop_assert!(f[i] <= 0.0, "coordinate {} pulled outward past max: {}", i, f[i]);
                // Moving outward it always pushes back, at least the spring force.
                if qd[i] >= 0.0 {
                    prop_assert!(f[i] <= -stops.stiffness[i] * over[i]);
                }
            } else if over[i] < 0.0 {
                prop_assert!(f[i] >= 0.0, "coordinate {} pulled outward past min: {}", i, f[i]);
                if qd[i] <= 0.0 {
                    prop_assert!(f[i] >= stops.stiffness[i] * -over[i]);
                }
            }
        }
    }
}

#[test]
fn leaving_a_stop_fast_feels_no_force() {
    // Just past the upper limit, moving back in faster than the spring can push: the clamp
    // keeps the damper from pulling it back out.
    let m = Model::default();
    let stops = EndStops::default();
    let mut q = Vector4::new(1.0, 0.5, 1.0, 0.2);
    q[THETA2] = m.limits().position[THETA2].max + 1e-4;
    let mut qd = Vector4::zeros();
    qd[THETA2] = -5.0;
    let f = end_stop_forces(&m, &stops, &State { q, qd });
    assert_eq!(f[THETA2], 0.0);
    // Entering at the same speed it brakes hard.
    qd[THETA2] = 5.0;
    let f = end_stop_forces(&m, &stops, &State { q, qd });
    assert!(f[THETA2] < -stops.damping[THETA2] * 5.0 * 0.99);
}

#[test]
fn unlimited_model_has_no_stops() {
    let m = Model::default().without_limits();
    let s = State {
        q: Vector4::new(100.0, -50.0, 7.0, 1e6),
        qd: Vector4::new(1.0, 1.0, 1.0, 1.0),
    };
    assert_eq!(
        end_stop_forces(&m, &EndStops::default(), &s),
        Vector4::zeros()
    );
}
