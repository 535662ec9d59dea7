//! The plant on the 4-DOF chain of `examples/models/around-chair.toml`: the track round the
//! chair (lines and arcs, `q = [theta1, theta2, theta3, s]`), no rail. Four-entry joint vectors
//! named with `s`, the tool from the chain's kinematics (off the straight line on the arcs),
//! the hold, energy under zero torque, and a fingerprint that tells the track from the
//! straight one.

use std::path::{Path, PathBuf};

use wmra_bus::ServiceParams;
use wmra_model::chain::dynamics::energy;
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_plant::checkpoint;
use wmra_plant::clock::Clock;
use wmra_plant::Params;
use wmra_proto::valid;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../examples/models/{name}"))
}

fn chair() -> Chain {
    let c = Chain::from_file(&example("around-chair.toml")).expect("the example model loads");
    assert_eq!((c.dof(), c.is_straight()), (4, false));
    c
}

/// On the front-right corner's arc (s in [0.54, 0.697]).
const ON_THE_ARC: [f64; 4] = [1.2, 0.7, 1.2, 0.62];

fn params_at(q: [f64; 4], qd: [f64; 4]) -> Params {
    Params {
        initial_q: Some(q.to_vec()),
        initial_qd: Some(qd.to_vec()),
        ..Params::default()
    }
}

#[test]
fn the_defaults_validate_and_errors_name_s() {
    let c = chair();
    Params::default()
        .validate(&c)
        .expect("the defaults validate");
    let h = wmra_plant::params::HOME;
    assert_eq!(
        Params::default().initial_q(&c),
        Vector5::new(h[0], h[1], h[2], 0.0, 0.0)
    );
    let len = c.track().length();
    let e = Params::parse(&format!("initial_q = [1.2, 0.7, 1.2, {}]", len + 0.1))
        .expect("parses")
        .validate(&c)
        .expect_err("beyond the track's end")
        .to_string();
    assert!(
        e.contains("initial_q[3] (s)") && e.contains(&format!("[0, {len}]")),
        "{e}"
    );
    let e = Params::parse("initial_q = [1.2, 0.7, 1.2, 0.62, 0.0]")
        .expect("parses")
        .validate(&c)
        .expect_err("5 entries at 4 DOF")
        .to_string();
    assert!(
        e.contains("initial_q =") && e.contains("the model has 4 DOF [theta1, theta2, theta3, s]"),
        "{e}"
    );
}

#[test]
fn states_carry_four_entries_and_the_tool_on_the_curved_track() {
    let c = chair();
    let mut clock = Clock::new(c.clone(), params_at(ON_THE_ARC, [0.0; 4]), 5);
    let msg = clock.state_message(wmra_proto::header_in("plant/main", 5));
    let v = valid::joint_state(&msg, 4).expect("a valid 4-DOF JointState");
    let tool = c.tool_position(&v.q);
    assert_eq!(v.tool, Some([tool.x, tool.y, tool.z]));
    // Not where the straight track would put it.
    let straight = Chain::default().tool_position(&v.q);
    assert!((tool - straight).norm() > 0.01, "{tool} vs {straight}");
    let tau = clock.hold_torque();
    assert_eq!(tau[4], 0.0, "slot 4 stays 0 at 4 DOF");
    clock.advance(&tau).expect("step");
    let msg = clock.state_message(wmra_proto::header_in("plant/main", 5));
    assert_eq!((msg.q.len(), msg.applied_tau.len()), (4, 4));
}

#[test]
fn the_safe_hold_holds_the_arm_still_on_the_arc() {
    let mut clock = Clock::new(chair(), params_at(ON_THE_ARC, [0.0; 4]), 5);
    let q0 = clock.state().q;
    for _ in 0..2000 {
        let tau = clock.hold_torque();
        clock.advance(&tau).expect("step");
    }
    approx::assert_abs_diff_eq!(clock.state().q, q0, epsilon = 1e-12);
}

#[test]
fn zero_torque_conserves_energy_round_the_corner() {
    let c = chair();
    let lim = c.position_limits();
    // The carriage coasts along the arc while the arm swings.
    let mut clock = Clock::new(c.clone(), params_at(ON_THE_ARC, [0.6, 0.4, -0.5, 0.25]), 5);
    let e = |q: &Vector5<f64>, qd: &Vector5<f64>| energy(&c, q, qd).total();
    let e0 = e(&clock.state().q, &clock.state().qd);
    let mut drift: f64 = 0.0;
    let mut margin = f64::INFINITY;
    // 0.12 s: the arm falls onto theta3's limit at about 0.14 s.
    for _ in 0..120 {
        clock.advance(&Vector5::zeros()).expect("step");
        let s = clock.state();
        drift = drift.max((e(&s.q, &s.qd) - e0).abs());
        for (q, r) in s.q.iter().zip(&lim).take(4) {
            margin = margin.min(q - r.min).min(r.max - q);
        }
        assert_eq!((s.q[4], s.qd[4]), (0.0, 0.0));
    }
    eprintln!(
        "0.12 s at dt = 1 ms: max |E - E0| = {drift:e} J (E0 = {e0} J); nearest limit {margin}"
    );
    assert!(
        margin > 1e-3,
        "the end stops stay far away: margin {margin}"
    );
    // Measured: max |E - E0| = 1.8e-11 J (E0 = 0.618 J; RK4's truncation while the arm falls
    // under gravity), the nearest limit 0.21 away.
    assert!(drift < 1e-10, "energy drift {drift:e} J beyond 1e-10 J");
}

#[test]
fn the_fingerprint_tells_the_track_round_the_chair_from_the_straight_one() {
    let c = chair();
    let p = Params::default();
    let mut clock = Clock::new(c.clone(), p.clone(), 5);
    let cp = clock.checkpoint("r");
    let path = Path::new("r.plant.json");
    cp.check(path, "r", &checkpoint::physics(&c, &p), None)
        .expect("the same model");
    let e = cp
        .check(path, "r", &checkpoint::physics(&Chain::default(), &p), None)
        .expect_err("the straight track")
        .to_string();
    assert!(e.contains("physics.track"), "{e}");
    assert!(!checkpoint::physics(&Chain::default(), &p).contains("\"track\""));
    clock.advance(&Vector5::zeros()).expect("step");
}
