//! The plant on the 5-DOF chain of `examples/models/around-chair-rail.toml`: the track round the
//! chair and the vertical rail `z_b` under the arm's base. The clock holds still under its safe
//! hold, conserves energy under zero torque, publishes five-entry joint vectors, refuses a
//! torque of the wrong length or beyond the rail's bound, and resumes from a five-entry
//! checkpoint bit-identically (and refuses one of another model).

use std::path::{Path, PathBuf};

use wmra_bus::ServiceParams;
use wmra_model::chain::dynamics::energy;
use wmra_model::chain::integrator::ChainState;
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_plant::checkpoint::{self, Checkpoint};
use wmra_plant::clock::{Clock, TorqueVerdict};
use wmra_plant::history::History;
use wmra_plant::Params;
use wmra_proto::{v1, valid};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../examples/models/{name}"))
}

fn rail() -> Chain {
    let c = Chain::from_file(&example("around-chair-rail.toml")).expect("the example model loads");
    assert_eq!(c.dof(), 5);
    c
}

/// A pose inside every limit of the rail model: the carriage on the front-right corner's arc
/// (s in [0.54, 0.697]), the base 10 cm below the track's plane.
const INSIDE: [f64; 5] = [1.2, 0.7, 1.2, 0.62, -0.1];

fn params_at(q: [f64; 5], qd: [f64; 5]) -> Params {
    Params {
        initial_q: Some(q.to_vec()),
        initial_qd: Some(qd.to_vec()),
        ..Params::default()
    }
}

fn goal(id: u64, start: Option<f64>) -> v1::Goal {
    v1::Goal {
        start_time: start,
        ..wmra_testkit::goal("test", id, [0.1, 0.5, 0.2])
    }
}

#[test]
fn the_default_start_on_the_rail_is_home_with_s_and_z_b_clamped_into_their_ranges() {
    let c = rail();
    let p = Params::default();
    p.validate(&c).expect("the defaults validate at 5 DOF");
    let q = p.initial_q(&c);
    // s = HOME's y_b = 0 is in [0, L]; z_b = 0 is in the rail's [-0.5, 0.3].
    let h = wmra_plant::params::HOME;
    assert_eq!(q, Vector5::new(h[0], h[1], h[2], 0.0, 0.0));
    assert_eq!(p.initial_qd(&c), Vector5::zeros());
}

#[test]
fn the_safe_hold_holds_the_arm_still_on_the_rail() {
    let c = rail();
    let p = params_at(INSIDE, [0.0; 5]);
    p.validate(&c).expect("inside the limits");
    let mut clock = Clock::new(c, p, 5);
    let q0 = clock.state().q;
    for _ in 0..2000 {
        let tau = clock.hold_torque();
        assert!(tau[4] > 0.0, "the rail carries the arm's weight: {tau}");
        clock.advance(&tau).expect("step");
    }
    let s = clock.state();
    approx::assert_abs_diff_eq!(s.q, q0, epsilon = 1e-12);
    approx::assert_abs_diff_eq!(s.qd, Vector5::zeros(), epsilon = 1e-12);
}

#[test]
fn the_safe_hold_brakes_a_moving_arm_on_the_rail() {
    let c = rail();
    let qd0 = [0.3, -0.2, 0.25, 0.1, -0.15];
    let p = params_at(INSIDE, qd0);
    let rate = p.hold_deceleration;
    let mut clock = Clock::new(c, p, 5);
    // tau = G + V - M rate qd: qd'' = -rate qd, so |qd| falls as exp(-rate t).
    for _ in 0..500 {
        let tau = clock.hold_torque();
        clock.advance(&tau).expect("step");
    }
    let left = clock.state().qd.amax() / Vector5::from(qd0).amax();
    let expected = (-rate * 0.5).exp();
    assert!(
        left < 2.0 * expected,
        "after 0.5 s at {rate}/s: {left:e} of the speed left, expected about {expected:e}"
    );
}

#[test]
fn zero_torque_conserves_energy_on_the_rail() {
    let c = rail();
    let p = params_at(INSIDE, [0.6, 0.4, -0.5, 0.25, 0.5]);
    p.validate(&c).expect("inside the limits");
    let lim = c.position_limits();
    let mut clock = Clock::new(c.clone(), p, 5);
    let e = |s: &ChainState| energy(&c, &s.q, &s.qd).total();
    let e0 = e(clock.state());
    let scale = energy(&c, &clock.state().q, &clock.state().qd).kinetic;
    assert!(scale > 0.1, "a real motion: T0 = {scale} J");
    let mut drift: f64 = 0.0;
    let mut margin = f64::INFINITY;
    for _ in 0..250 {
        clock.advance(&Vector5::zeros()).expect("step");
        let s = clock.state();
        drift = drift.max((e(s) - e0).abs());
        for (q, r) in s.q.iter().zip(&lim) {
            margin = margin.min(q - r.min).min(r.max - q);
        }
    }
    // Measured: max |E - E0| = 1.3e-14 J over these 0.25 s (E0 = -0.257 J, T0 = 0.189 J), the
    // nearest limit 0.22 away at the end (later the arm folds onto theta2's limit).
    eprintln!(
        "0.25 s at dt = 1 ms: max |E - E0| = {drift:e} J (E0 = {e0} J, T0 = {scale} J); nearest limit {margin}"
    );
    assert!(
        margin > 1e-3,
        "the end stops stay far away: margin {margin}"
    );
    assert!(drift < 1e-12, "energy drift {drift:e} J beyond 1e-12 J");
}

#[test]
fn the_plant_publishes_five_entry_joint_vectors_on_the_rail() {
    let c = rail();
    let qd0 = [0.1, 0.0, -0.1, 0.05, 0.02];
    let mut clock = Clock::new(c.clone(), params_at(INSIDE, qd0), 5);
    clock.admit(&goal(1, Some(0.0))).expect("admitted");
    let h = wmra_proto::header_in("plant/main", 5);
    let adm = clock.admission_messages(&h);
    assert_eq!(adm.len(), 1);
    let a = valid::admission(&adm[0].1, 5).expect("a valid 5-DOF Admission");
    assert_eq!(a.q, Vector5::from(INSIDE));
    assert_eq!(a.qd, Vector5::from(qd0));
    let msg = clock.state_message(h.clone());
    assert_eq!((msg.q.len(), msg.qd.len()), (5, 5));
    assert!(msg.applied_tau.is_empty());
    let v = valid::joint_state(&msg, 5).expect("a valid 5-DOF JointState");
    let tool = c.tool_position(&v.q);
    assert_eq!(v.tool, Some([tool.x, tool.y, tool.z]));
    assert!(
        valid::joint_state(&msg, 4).is_err(),
        "not a 4-DOF JointState"
    );

    let mut hist = History::new(10, 5);
    hist.on_state(&msg);
    let tau = clock.hold_torque();
    hist.on_torque(0, &tau);
    clock.advance(&tau).expect("step");
    let msg = clock.state_message(h.clone());
    assert_eq!(msg.applied_tau, tau.iter().copied().collect::<Vec<_>>());
    hist.on_state(&msg);
    let r = hist.replies(&h, 0);
    let view = valid::state_history(&r[0], 5).expect("a valid 5-DOF StateHistory");
    assert_eq!(view.steps.len(), 2);
    assert_eq!(view.steps[0].2, Some(tau));
}

#[test]
fn torque_commands_are_checked_with_five_entries_and_the_rail_bound() {
    let c = rail();
    let mut clock = Clock::new(c.clone(), params_at(INSIDE, [0.0; 5]), 5);
    let hold = clock.hold_torque();
    let cmd = |tau: Vec<f64>| v1::TorqueCommand {
        header: Some(wmra_proto::header_in("dynamics/main", 5)),
        step: 0,
        tau,
        ..Default::default()
    };
    let five: Vec<f64> = hold.iter().copied().collect();
    match clock.check_torque(&cmd(five.clone())) {
        TorqueVerdict::Accept(t) => assert_eq!(t, hold),
        v => panic!("{v:?}"),
    }
    match clock.check_torque(&cmd(five[..4].to_vec())) {
        TorqueVerdict::Refuse(r, h) => {
            assert!(r.contains("TorqueCommand.tau") && r.contains("5"), "{r}");
            assert_eq!(h, hold, "the safe hold instead");
        }
        v => panic!("{v:?}"),
    }
    let effort = c.effort_limits()[4];
    let mut absurd = five;
    absurd[4] = 10.0 * effort + 1.0;
    match clock.check_torque(&cmd(absurd)) {
        TorqueVerdict::Refuse(r, _) => assert!(
            r.contains("tau[4] (z_b)") && r.contains(&format!("±{}", 10.0 * effort)),
            "{r}"
        ),
        v => panic!("{v:?}"),
    }
}

fn bits(c: &Clock) -> Vec<u64> {
    c.state()
        .q
        .iter()
        .chain(c.state().qd.iter())
        .map(|x| x.to_bits())
        .collect()
}

#[test]
fn a_five_dof_checkpoint_resumes_bit_identically_and_only_on_its_model() {
    let c = rail();
    let p = params_at(INSIDE, [0.2, -0.1, 0.1, 0.05, 0.1]);
    let mut a = Clock::new(c.clone(), p.clone(), 5);
    a.admit(&goal(1, Some(0.0))).expect("admitted");
    a.state_message(wmra_proto::header_in("p", 5));
    a.admit(&goal(2, Some(0.3))).expect("admitted");
    let nudge = Vector5::new(0.01, -0.02, 0.03, 0.5, -0.4);
    let dir = std::env::temp_dir().join(format!("wmra-plant-rail-{}", std::process::id()));
    let path = checkpoint::path_in(&dir, "r");
    for k in 0..400u64 {
        if k == 150 {
            // On disk and back, as a restarted plant reads it.
            a.checkpoint("r").write(&path).expect("write");
        }
        a.state_message(wmra_proto::header_in("p", 5));
        let tau = a.hold_torque() + nudge;
        a.advance(&tau).expect("step");
    }
    let cp = Checkpoint::read(&path).expect("read").expect("there");
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!((cp.q.len(), cp.qd.len()), (5, 5));
    assert_eq!(cp.applied.as_ref().map(Vec::len), Some(5));
    let phys = checkpoint::physics(&c, &p);
    cp.check(&path, "r", &phys, Some(5))
        .expect("the same run and physics");

    let mut b = Clock::resume(c, p.clone(), &cp).expect("resumes");
    assert_eq!(b.step(), 150);
    assert_eq!(
        b.checkpoint("r"),
        cp,
        "the resumed clock's checkpoint is the same"
    );
    for _ in 150..400u64 {
        b.state_message(wmra_proto::header_in("p", 5));
        let tau = b.hold_torque() + nudge;
        b.advance(&tau).expect("step");
    }
    assert_eq!(bits(&a), bits(&b));
    let h = wmra_proto::header_in("p", 5);
    assert_eq!(a.state_message(h.clone()), b.state_message(h));
    assert_eq!(a.checkpoint("r"), b.checkpoint("r"));

    // Another model file is refused, naming what differs.
    let four = Chain::from_file(&example("around-chair.toml")).expect("loads");
    let e = cp
        .check(
            &path,
            "r",
            &checkpoint::physics(&four, &Params::default()),
            None,
        )
        .expect_err("no rail")
        .to_string();
    assert!(e.contains("physics.rail"), "{e}");
    let e = cp
        .check(
            &path,
            "r",
            &checkpoint::physics(&Chain::default(), &Params::default()),
            None,
        )
        .expect_err("the straight track")
        .to_string();
    assert!(e.contains("physics.track"), "{e}");
    // And a clock of another DOF count cannot take its joint lists.
    let e = Clock::resume(four, Params::default(), &cp).expect_err("5 entries at 4 DOF");
    assert!(e.contains("checkpoint q") && e.contains("4"), "{e}");
}

#[test]
fn a_four_entry_initial_q_is_refused_on_the_rail() {
    let c = rail();
    let e = Params::parse(
        "initial_q = [1.5707963267948966, 0.7853981633974483, 1.5707963267948966, 0.0]",
    )
    .expect("parses")
    .validate(&c)
    .expect_err("4 entries at 5 DOF")
    .to_string();
    assert!(
        e.contains("initial_q =")
            && e.contains("the model has 5 DOF [theta1, theta2, theta3, s, z_b]"),
        "{e}"
    );
    let e = Params::parse("initial_q = [1.2, 0.7, 1.2, 0.62, 0.5]")
        .expect("parses")
        .validate(&c)
        .expect_err("z_b above the rail")
        .to_string();
    assert!(
        e.contains("initial_q[4] (z_b) = 0.5") && e.contains("[-0.5, 0.3]"),
        "{e}"
    );
}
