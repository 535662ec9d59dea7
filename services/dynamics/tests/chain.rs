//! The dynamics service on the extended chain (track and rail), with the example model files: the
//! track round the chair (`around-chair.toml`, 4 DOF `[theta1, theta2, theta3, s]`) and with
//! the vertical rail (`around-chair-rail.toml`, 5 DOF `[.., s, z_b]`). The closed loop runs
//! in-process: the chain's RK4 plant step (`plant_step`, 1 ms, the plant's defaults) under the
//! command of [`computed_torque`] or of the [`Controller`] over wire messages.

mod common;

use std::path::Path;

use approx::assert_relative_eq;
use common::state_dof;
use wmra_dynamics::controller::{Controller, Output};
use wmra_dynamics::{computed_torque, Config, Gains, Params, Reference};
use wmra_model::chain::dynamics::gravity_terms;
use wmra_model::chain::integrator::{plant_step, ChainEndStops, ChainState};
use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::trajectory::Trajectory;
use wmra_model::Vector5;
use wmra_proto::topics::Topics;
use wmra_proto::v1;
use wmra_wire::codec::trajectory_to_proto;

/// The plant's default step, s.
const DT: f64 = 1e-3;

fn example(name: &str) -> Chain {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/models")
        .join(name);
    Chain::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// 5 DOF: round the chair, on the rail.
fn rail() -> Chain {
    let c = example("around-chair-rail.toml");
    assert_eq!(c.dof(), 5);
    c
}

/// 4 DOF: round the chair, no rail.
fn around() -> Chain {
    let c = example("around-chair.toml");
    assert_eq!((c.dof(), c.is_straight()), (4, false));
    c
}

/// A pose inside every limit with the carriage on the front-right corner's arc (s in
/// [0.54, 0.54 + 0.05 pi]) and, at 5 DOF, the base 0.1 m up the rail.
fn on_the_corner(dof: usize) -> Vector5<f64> {
    let zb = if dof == 5 { 0.1 } else { 0.0 };
    Vector5::new(1.2, 0.5, 1.0, 0.60, zb)
}

fn controller(chain: Chain) -> Controller {
    Controller::new(Config {
        topics: Topics::new("t").expect("run"),
        instance: "main".into(),
        model: chain,
        params: Params::default(),
    })
}

/// The commands among `out`, as the bus carries them.
fn commands(ctl: &Controller, out: &[Output]) -> Vec<v1::TorqueCommand> {
    out.iter()
        .filter_map(|o| match o {
            Output::Publish(c) => Some(ctl.message(c)),
            Output::Event(_) => None,
        })
        .collect()
}

fn events(out: &[Output]) -> Vec<&wmra_bus::EventSpec<'static>> {
    out.iter()
        .filter_map(|o| match o {
            Output::Event(e) => Some(e),
            Output::Publish(_) => None,
        })
        .collect()
}

fn plan_result(
    goal: u64,
    step: u64,
    tr: &Trajectory,
    qf: &Vector5<f64>,
    dof: usize,
) -> v1::PlanResult {
    v1::PlanResult {
        header: Some(wmra_proto::header("planner/default")),
        goal_id: goal,
        step,
        outcome: Some(v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
            tr, qf, dof,
        ))),
        info: None,
    }
}

fn vec5(v: &[f64]) -> Vector5<f64> {
    Vector5::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0))
}

/// Every coordinate of `q` strictly inside the chain's position limits (no end stop acts).
fn assert_inside(c: &Chain, q: &Vector5<f64>) {
    let lim = c.position_limits();
    for j in 0..c.dof() {
        assert!(
            lim[j].min < q[j] && q[j] < lim[j].max,
            "{} = {} outside [{}, {}]",
            c.joint_names()[j],
            q[j],
            lim[j].min,
            lim[j].max
        );
    }
}

/// Closed loop against a held reference from a perturbed state at rest: each coordinate's
/// error follows the critically damped `e(t) = e0 (1 + w t) exp(-w t)` (w = 30 rad/s) within
/// 1 % of `e0` at 0.1 s (0.4 % seen: the command is held over each 1 ms step), and after
/// 0.5 s every error is below 1e-6 (rad, m; 3.2e-7 seen, analytically 16 exp(-15) e0 = 2.4e-7
/// for e0 = 0.05) and every speed below 2e-5 (rad/s, m/s; 8.6e-6 seen).
fn converges_to_a_held_reference(c: &Chain) {
    let dof = c.dof();
    let gains = Gains::critically_damped(30.0);
    let q_ref = on_the_corner(dof);
    assert_inside(c, &q_ref);
    let reference = Reference::hold(q_ref);
    let mut e0 = Vector5::new(0.05, -0.05, 0.05, 0.03, -0.03);
    if dof < 5 {
        e0[Z_B] = 0.0;
    }
    let stops = ChainEndStops::default();
    let mut x = ChainState::at_rest(q_ref - e0);
    for k in 1..=500 {
        let t = computed_torque(c, &gains, &x.q, &x.qd, &reference);
        assert_eq!(t.first_non_finite(), None);
        if dof < 5 {
            assert_eq!(t.tau[Z_B], 0.0, "no rail: slot 4 carries nothing");
        }
        x = plant_step(c, &stops, &x, &t.tau, DT, 1).expect("steps");
        assert_inside(c, &x.q);
        let time = k as f64 * DT;
        if k == 100 {
            let decay = (1.0 + 30.0 * time) * (-30.0 * time).exp();
            for j in 0..dof {
                let e = q_ref[j] - x.q[j];
                assert!(
                    (e - e0[j] * decay).abs() < 0.01 * e0[j].abs(),
                    "{} at {time} s: error {e}, critically damped {}",
                    c.joint_names()[j],
                    e0[j] * decay
                );
            }
        }
    }
    for j in 0..dof {
        let e = q_ref[j] - x.q[j];
        assert!(
            e.abs() < 1e-6,
            "{}: error {e} after 0.5 s",
            c.joint_names()[j]
        );
        assert!(
            x.qd[j].abs() < 2e-5,
            "{}: speed {} after 0.5 s",
            c.joint_names()[j],
            x.qd[j]
        );
    }
    if dof < 5 {
        assert_eq!((x.q[Z_B], x.qd[Z_B]), (0.0, 0.0));
    }
}

#[test]
fn closed_loop_on_the_rail_converges_to_a_held_reference() {
    converges_to_a_held_reference(&rail());
}

#[test]
fn closed_loop_round_the_chair_converges_to_a_held_reference() {
    converges_to_a_held_reference(&around());
}

/// At rest on the reference the command is the chain's gravity terms (and pure feed-forward),
/// with `dof` entries on the wire.
fn at_rest_the_command_is_gravity(c: Chain) -> v1::TorqueCommand {
    let dof = c.dof();
    let q = on_the_corner(dof);
    let g = gravity_terms(&c, &q);
    // The control law alone.
    let t = computed_torque(
        &c,
        &Gains::critically_damped(30.0),
        &q,
        &Vector5::zeros(),
        &Reference::hold(q),
    );
    for j in 0..5 {
        assert_relative_eq!(t.tau[j], g[j], epsilon = 1e-12, max_relative = 1e-12);
    }
    assert_eq!(t.feedback, Vector5::zeros());
    // Through the controller: a JointState of `dof` entries, no plan.
    let mut ctl = controller(c);
    let out = ctl.on_state(&state_dof(0, q, Vector5::zeros(), vec![], dof));
    assert!(events(&out).is_empty(), "{:?}", events(&out));
    let cmd = commands(&ctl, &out).remove(0);
    for v in [
        &cmd.tau,
        &cmd.feedforward,
        &cmd.feedback,
        &cmd.q_ref,
        &cmd.qd_ref,
    ] {
        assert_eq!(v.len(), dof);
    }
    for j in 0..dof {
        assert_relative_eq!(cmd.tau[j], g[j], epsilon = 1e-12, max_relative = 1e-12);
        assert_eq!(cmd.feedback[j], 0.0);
        assert_eq!(cmd.q_ref[j], q[j]);
    }
    assert_eq!(cmd.tau, cmd.feedforward);
    cmd
}

#[test]
fn at_rest_on_the_reference_the_command_is_the_chain_s_gravity_on_the_rail() {
    let c = rail();
    // The rail's actuator holds up all but the carriage, the slider and the arm: m g, about
    // 9.5 N (docs/model.md).
    let lifted = c.total_mass() - c.model().bodies().carriage.mass;
    let g = -c.model().gravity().z;
    let cmd = at_rest_the_command_is_gravity(c);
    assert_relative_eq!(cmd.tau[Z_B], lifted * g, max_relative = 1e-12);
    assert!((9.0..10.0).contains(&cmd.tau[Z_B]), "{}", cmd.tau[Z_B]);
}

#[test]
fn at_rest_on_the_reference_the_command_is_the_chain_s_gravity_round_the_chair() {
    let cmd = at_rest_the_command_is_gravity(around());
    assert_eq!(cmd.tau.len(), 4);
}

/// The controller tracks a 5-DOF plan over the wire (PlanResult with 5 polynomials, JointState
/// and TorqueCommand with 5 entries) from a perturbed start: past the 0.3 s transient it stays
/// within 1e-4 of the reference (3e-5 seen), and 0.5 s after the reference ends it is on its
/// target within 1e-6 (rad, m; 3e-10 seen), `reference_done` set.
#[test]
fn the_controller_tracks_a_rail_plan_over_the_wire() {
    let c = rail();
    let dof = 5;
    let q_start = on_the_corner(dof);
    // Along the arc and down the rail, the arm folding a little.
    let qf = Vector5::new(1.5, 0.4, 1.1, 0.66, -0.1);
    assert_inside(&c, &qf);
    let tr = Trajectory::cubic(0.0, q_start, qf, 1.0).expect("valid");
    let mut ctl = controller(c.clone());
    let stops = ChainEndStops::default();
    let mut x = ChainState::at_rest(q_start + Vector5::new(0.02, -0.02, 0.02, 0.01, 0.01));
    let s0 = state_dof(0, x.q, x.qd, vec![1], dof);
    assert!(ctl.on_state(&s0).is_empty(), "waits for its plan");
    let out = ctl.on_plan(&plan_result(1, 0, &tr, &qf, dof));
    let mut cmd = commands(&ctl, &out).remove(0);
    let mut worst_tracking = 0.0f64;
    for k in 1..=1500u64 {
        assert_eq!(cmd.step, k - 1);
        assert_eq!(cmd.goal_id, 1);
        assert_eq!(cmd.tau.len(), dof);
        x = plant_step(&c, &stops, &x, &vec5(&cmd.tau), DT, 1).expect("steps");
        assert_inside(&c, &x.q);
        let out = ctl.on_state(&state_dof(k, x.q, x.qd, vec![], dof));
        let warnings = events(&out);
        assert!(warnings.is_empty(), "step {k}: {warnings:?}");
        cmd = commands(&ctl, &out).remove(0);
        if k >= 300 {
            let r = vec5(&cmd.q_ref);
            worst_tracking = worst_tracking.max((r - x.q).amax());
        }
    }
    // Past the transient (0.3 s) the plan is tracked to 1e-4 all the way.
    assert!(worst_tracking < 1e-4, "{worst_tracking}");
    assert!(cmd.reference_done);
    for j in 0..dof {
        assert!(
            (x.q[j] - qf[j]).abs() < 1e-6,
            "{}: {} vs target {}",
            c.joint_names()[j],
            x.q[j],
            qf[j]
        );
    }
}

#[test]
fn messages_of_another_dof_count_are_refused() {
    let mut ctl = controller(rail());
    let q = on_the_corner(5);
    // A 4-entry state on the 5-DOF model.
    let out = ctl.on_state(&state_dof(0, q, Vector5::zeros(), vec![], 4));
    assert!(commands(&ctl, &out).is_empty());
    let ev = events(&out);
    assert_eq!(ev[0].code, "invalid_state");
    assert!(
        ev[0]
            .message
            .contains("JointState.q: has 4 entries, expected 5 [theta1, theta2, theta3, s, z_b]"),
        "{}",
        ev[0].message
    );
    // A 4-DOF plan for a goal of the 5-DOF run: the goal ends rejected (plan_refused).
    assert!(ctl
        .on_state(&state_dof(1, q, Vector5::zeros(), vec![2], 5))
        .is_empty());
    let tr = Trajectory::cubic(0.0, q, q, 1.0).expect("valid");
    let out = ctl.on_plan(&plan_result(2, 1, &tr, &q, 4));
    assert_eq!(events(&out)[0].code, "plan_refused");
    let cmd = commands(&ctl, &out).remove(0);
    assert_eq!((cmd.goal_id, cmd.latest_goal_id), (0, 2));
    assert_eq!(cmd.tau.len(), 5);
    let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
    assert_eq!(rej.code, "plan_refused");
}

#[test]
fn effort_warnings_name_the_chain_s_coordinates_and_units() {
    // The rail: a reference 0.3 m above the base asks 900 * 0.3 m/s² of about 1 kg, over the
    // rail's 50 N.
    let c = rail();
    let mut ctl = controller(c);
    let q = on_the_corner(5);
    let qf = q + Vector5::new(0.0, 0.0, 0.0, 0.0, 0.15);
    let tr = Trajectory::cubic(0.0, qf, qf, 1.0).expect("valid");
    ctl.on_plan(&plan_result(1, 0, &tr, &qf, 5));
    let far = q - Vector5::new(0.0, 0.0, 0.0, 0.0, 0.15);
    let out = ctl.on_state(&state_dof(1, far, Vector5::zeros(), vec![], 5));
    let cmd = commands(&ctl, &out).remove(0);
    assert!(cmd.tau[Z_B] > 50.0, "{}", cmd.tau[Z_B]);
    let ev = events(&out);
    let rail_ev = ev
        .iter()
        .find(|e| e.message.contains("tau[4] (z_b)"))
        .expect("a warning for the rail");
    assert_eq!(rail_ev.code, "effort_limit");
    assert!(
        rail_ev
            .message
            .contains(" N exceeds the effort limit 50 N;"),
        "{}",
        rail_ev.message
    );
    // Round the chair: the track's coordinate is `s`, a force.
    let mut ctl = controller(around());
    let q = on_the_corner(4);
    let qf = q + Vector5::new(0.0, 0.0, 0.0, 0.2, 0.0);
    let tr = Trajectory::cubic(0.0, qf, qf, 1.0).expect("valid");
    ctl.on_plan(&plan_result(1, 0, &tr, &qf, 4));
    let far = q - Vector5::new(0.0, 0.0, 0.0, 0.2, 0.0);
    let out = ctl.on_state(&state_dof(1, far, Vector5::zeros(), vec![], 4));
    let s_ev = events(&out)
        .into_iter()
        .find(|e| e.message.contains(&format!("tau[{S}] (s)")))
        .expect("a warning for the track");
    assert!(
        s_ev.message.contains(" N exceeds the effort limit 50 N;"),
        "{}",
        s_ev.message
    );
    assert_eq!(commands(&ctl, &out)[0].tau.len(), 4);
}

#[test]
fn without_the_rail_slot_4_stays_zero_even_on_non_finite_input() {
    // On the curved 4-DOF track the general dynamics runs (0 · NaN would be NaN in slot 4).
    let c = around();
    let q = on_the_corner(4);
    let bad = Vector5::new(f64::NAN, 0.0, 0.0, 0.0, 0.0);
    let t = computed_torque(
        &c,
        &Gains::critically_damped(30.0),
        &bad,
        &Vector5::zeros(),
        &Reference::hold(q),
    );
    assert!(t.tau[0].is_nan());
    assert_eq!((t.tau[Z_B], t.feedforward[Z_B]), (0.0, 0.0));
    assert_eq!(
        t.first_non_finite().map(|(f, i, _)| (f, i)),
        Some(("tau", 0))
    );
}
