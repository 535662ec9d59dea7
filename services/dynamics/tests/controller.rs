//! The dynamics controller alone (no bus): waiting for plans, repeated and stale states, the
//! active-trajectory rule, refusals of plans that break the contract, plan timeouts, epochs.

mod common;

use common::{list4, q0};
use wmra_bus::EventSpec;
use wmra_dynamics::controller::{Controller, Output};
use wmra_dynamics::{Config, Params};
use wmra_model::chain::Chain;
use wmra_model::trajectory::Trajectory;
use wmra_model::Vector5;
use wmra_proto::topics::Topics;
use wmra_proto::v1;
use wmra_wire::codec::trajectory_to_proto;

fn controller() -> Controller {
    Controller::new(Config {
        topics: Topics::new("t").expect("run"),
        instance: "main".into(),
        model: Chain::default(),
        params: Params::default(),
    })
}

fn state(step: u64, q: Vector5<f64>, admitted: Vec<u64>) -> v1::JointState {
    common::state(step, q, Vector5::zeros(), admitted)
}

fn plan_result(goal: u64, step: u64) -> v1::PlanResult {
    let qf = Vector5::new(1.3, 0.4, 1.0, 0.2, 0.0);
    let tr = Trajectory::cubic(step as f64 * 1e-3, q0(), qf, 1.0).expect("valid");
    v1::PlanResult {
        header: Some(wmra_proto::header("planner/default")),
        goal_id: goal,
        step,
        outcome: Some(v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
            &tr, &qf, 4,
        ))),
        info: None,
    }
}

/// The commands among `out`, as the bus carries them (4 DOF, from `dynamics/main`).
fn commands(out: &[Output]) -> Vec<v1::TorqueCommand> {
    out.iter()
        .filter_map(|o| match o {
            Output::Publish(c) => {
                Some(c.to_message(wmra_proto::header_in("dynamics/main", c.epoch), 4))
            }
            Output::Event(_) => None,
        })
        .collect()
}

fn events(out: &[Output]) -> Vec<&EventSpec<'static>> {
    out.iter()
        .filter_map(|o| match o {
            Output::Event(e) => Some(e),
            Output::Publish(_) => None,
        })
        .collect()
}

#[test]
fn without_a_plan_it_holds_against_gravity() {
    let mut c = controller();
    let out = c.on_state(&state(0, q0(), vec![]));
    let cmd = commands(&out).remove(0);
    assert_eq!(cmd.step, 0);
    assert_eq!(cmd.goal_id, 0);
    assert_eq!(cmd.q_ref, list4(&q0()));
    assert_eq!(cmd.qd_ref, vec![0.0; 4]);
    assert_eq!(cmd.feedback, vec![0.0; 4]);
    let g = wmra_model::chain::dynamics::gravity_terms(&Chain::default(), &q0());
    for j in 0..4 {
        approx::assert_relative_eq!(cmd.tau[j], g[j], epsilon = 1e-12);
    }
    assert_eq!(
        cmd.header.as_ref().map(|h| h.source.as_str()),
        Some("dynamics/main")
    );
}

#[test]
fn a_state_admitting_a_goal_waits_for_its_plan() {
    let mut c = controller();
    assert!(c.on_state(&state(10, q0(), vec![3])).is_empty());
    assert_eq!(c.pending_step(), Some(10));
    assert_eq!(c.waiting_for(), vec![(3, 10)]);
    // An unrelated plan does not release it.
    assert!(commands(&c.on_plan(&plan_result(9, 50))).is_empty());
    let out = c.on_plan(&plan_result(3, 10));
    let cmd = commands(&out).remove(0);
    assert_eq!((cmd.step, cmd.goal_id), (10, 3));
    assert_eq!(c.pending_step(), None);
    // On the reference at its start: pure feed-forward.
    assert_eq!(cmd.feedback, vec![0.0; 4]);
    assert_eq!(cmd.tau, cmd.feedforward);
    // The same plan again (history + live) changes nothing.
    assert!(c.on_plan(&plan_result(3, 10)).is_empty());
}

#[test]
fn repeated_and_earlier_states_get_the_same_command_again() {
    let mut c = controller();
    c.on_plan(&plan_result(1, 0));
    let a = commands(&c.on_state(&state(5, q0(), vec![])))
        .into_iter()
        .collect::<Vec<_>>();
    let b = commands(&c.on_state(&state(5, q0(), vec![])))
        .into_iter()
        .collect::<Vec<_>>();
    assert_eq!(a, b);
    assert_eq!(a.len(), 1);
    // An earlier state of the same run (a plant resumed from its checkpoint re-sends the steps
    // after it): answered as the first time, a pure function of the state and the plans.
    let c6 = commands(&c.on_state(&state(6, q0(), vec![])))[0].clone();
    let again4 = commands(&c.on_state(&state(4, q0(), vec![])))[0].clone();
    let mut fresh = controller();
    fresh.on_plan(&plan_result(1, 0));
    let first4 = commands(&fresh.on_state(&state(4, q0(), vec![])))[0].clone();
    assert_eq!(again4, first4);
    let next = c.on_state(&state(5, q0(), vec![]));
    assert_eq!(commands(&next)[0], a[0]);
    assert_eq!(commands(&c.on_state(&state(6, q0(), vec![])))[0], c6);
}

#[test]
fn the_command_is_a_pure_function_of_state_and_plans() {
    // `a` lives through the run; `b` starts at step 400 with the history, in another order.
    let q = q0() + Vector5::new(0.01, -0.02, 0.0, 0.001, 0.0);
    let mut a = controller();
    a.on_state(&state(0, q, vec![1]));
    a.on_plan(&plan_result(1, 0));
    for k in [100, 200] {
        a.on_state(&state(k, q, vec![]));
    }
    a.on_state(&state(300, q, vec![2]));
    a.on_plan(&plan_result(2, 300));
    let mut b = controller();
    b.on_plan(&plan_result(2, 300));
    b.on_plan(&plan_result(1, 0));
    let x = commands(&a.on_state(&state(400, q, vec![])))[0].clone();
    let y = commands(&b.on_state(&state(400, q, vec![])))[0].clone();
    assert_eq!(x, y);
    assert_eq!(x.goal_id, 2);
}

#[test]
fn rejected_plans_release_the_wait_but_never_become_active() {
    let mut c = controller();
    c.on_plan(&plan_result(1, 0));
    assert!(c.on_state(&state(20, q0(), vec![2])).is_empty());
    let rej = v1::PlanResult {
        header: Some(wmra_proto::header("planner/default")),
        goal_id: 2,
        step: 20,
        outcome: Some(v1::plan_result::Outcome::Rejected(v1::Rejection {
            code: "out_of_reach".into(),
            reason: "far".into(),
        })),
        info: None,
    };
    let out = c.on_plan(&rej);
    assert_eq!(commands(&out)[0].goal_id, 1);
}

#[test]
fn refused_messages_are_events_and_change_nothing() {
    let mut c = controller();
    let mut s = state(1, q0(), vec![]);
    s.q.pop();
    let out = c.on_state(&s);
    assert!(commands(&out).is_empty());
    let ev = events(&out);
    assert_eq!(ev[0].code, "invalid_state");
    assert!(ev[0].message.contains("JointState.q"), "{}", ev[0].message);
    let mut s = state(1, q0(), vec![]);
    s.t = f64::NAN;
    assert_eq!(events(&c.on_state(&s))[0].code, "invalid_state");
    assert!(c.last().is_none());
    assert_eq!(commands(&c.on_state(&state(1, q0(), vec![])))[0].step, 1);

    // A plan that breaks the contract, before its state: the goal ends rejected as soon
    // as its state admits it, and the state is answered (holding).
    let mut r = plan_result(4, 2);
    if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut r.outcome {
        t.segments[0].duration = -1.0;
    }
    let ev = c.on_plan(&r);
    let ev = events(&ev);
    assert_eq!(ev[0].code, "unaddressed_plan");
    assert!(ev[0]
        .message
        .contains("PlanResult.trajectory.segments[0].duration"));
    let out = c.on_state(&state(2, q0(), vec![4]));
    let cmd = commands(&out).remove(0);
    assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (2, 0, 4));
    let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
    assert_eq!(rej.code, "plan_refused");
    assert!(
        rej.reason.contains("segments[0].duration"),
        "{}",
        rej.reason
    );
    assert!(!cmd.reference_done);
}

#[test]
fn a_plan_that_breaks_the_contract_ends_its_goal() {
    let mut c = controller();
    assert!(c.on_state(&state(0, q0(), vec![1])).is_empty());
    let mut r = plan_result(1, 0);
    if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut r.outcome {
        t.segments[0].joints[1].coeffs.push(0.0);
    }
    let out = c.on_plan(&r);
    let cmd = commands(&out).remove(0);
    let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
    assert!(rej.reason.contains("at most 6"), "{}", rej.reason);
    assert_eq!(events(&out)[0].code, "plan_refused");
    assert_eq!(events(&out)[0].goal_id, 1);
}

#[test]
fn a_plan_not_addressed_to_the_goal_is_refused_and_changes_nothing() {
    let mut c = controller();
    assert!(c.on_state(&state(0, q0(), vec![1])).is_empty());
    // Each with the awaited goal's id (or the step it was admitted at): a goal not admitted
    // there, another step, another planner (valid or broken), no planner as its source.
    let mut other_step = plan_result(1, 3);
    other_step.step = 3;
    let mut other_planner = plan_result(1, 0);
    other_planner.header = Some(wmra_proto::header("planner/torque"));
    let mut nobody = plan_result(1, 0);
    nobody.header = Some(wmra_proto::header("cli/storm"));
    let mut broken = other_planner.clone();
    if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut broken.outcome {
        t.segments[0].duration = -1.0;
    }
    let cases = [
        (
            plan_result(99, 0),
            "PlanResult.goal_id = 99 is not a goal admitted",
        ),
        (
            other_step,
            "PlanResult.step = 3, but goal 1 was admitted at step 0",
        ),
        (
            other_planner,
            "planner \"torque\", but goal 1 is planned by \"default\"",
        ),
        (
            broken,
            "planner \"torque\", but goal 1 is planned by \"default\"",
        ),
        (nobody, "names no planner"),
    ];
    for (r, why) in cases {
        let out = c.on_plan(&r);
        assert!(commands(&out).is_empty(), "{why}: {out:?}");
        let ev = events(&out);
        assert_eq!(ev.len(), 1, "{why}");
        assert_eq!(ev[0].code, "unaddressed_plan", "{why}");
        assert!(ev[0].message.contains(why), "{}", ev[0].message);
        assert!(
            ev[0].message.contains("nothing changed"),
            "{}",
            ev[0].message
        );
        assert_eq!(
            c.awaited().len(),
            1,
            "goal 1 still waits for its planner: {why}"
        );
    }
    // Its own planner's plan then decides it.
    let out = c.on_plan(&plan_result(1, 0));
    let cmd = commands(&out).remove(0);
    assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (0, 1, 1));
    assert!(cmd.latest_goal_rejected.is_none());
}

#[test]
fn a_plan_of_an_earlier_epoch_is_refused_and_changes_nothing() {
    let mut c = controller();
    let mut s = state(0, q0(), vec![1]);
    s.header = Some(wmra_proto::header_in("plant/main", 5));
    assert!(c.on_state(&s).is_empty());
    let mut r = plan_result(1, 0);
    r.header = Some(wmra_proto::header_in("planner/default", 4));
    let out = c.on_plan(&r);
    let ev = events(&out);
    assert_eq!(ev[0].code, "unaddressed_plan");
    assert!(
        ev[0]
            .message
            .contains("header.epoch = 4 is an earlier run's (this run: 5)"),
        "{}",
        ev[0].message
    );
    assert_eq!(c.awaited().len(), 1);
}

#[test]
fn an_early_broken_plan_from_another_planner_does_not_end_the_goal() {
    let mut c = controller();
    assert_eq!(commands(&c.on_state(&state(0, q0(), vec![])))[0].step, 0);
    // Before its state: a broken plan from the wrong planner, then the right planner's.
    let mut wrong = plan_result(4, 2);
    wrong.header = Some(wmra_proto::header("planner/torque"));
    if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut wrong.outcome {
        t.segments[0].duration = -1.0;
    }
    assert_eq!(events(&c.on_plan(&wrong))[0].code, "unaddressed_plan");
    assert!(c.on_plan(&plan_result(4, 2)).is_empty());
    let out = c.on_state(&state(2, q0(), vec![4]));
    let cmd = commands(&out).remove(0);
    assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (2, 4, 4));
    assert!(cmd.latest_goal_rejected.is_none());
}

#[test]
fn an_overdue_plan_ends_its_goal_and_a_new_epoch_starts_afresh() {
    let mut c = controller();
    assert!(c.on_state(&state(0, q0(), vec![1])).is_empty());
    assert_eq!(c.awaited().len(), 1);
    let out = c.expire(1, 5.0);
    let cmd = commands(&out).remove(0);
    let rej = cmd.latest_goal_rejected.as_ref().expect("rejected");
    assert_eq!(rej.code, "plan_timeout");
    assert!(rej.reason.contains("plan_timeout = 5 s"), "{}", rej.reason);
    // A new run on the same run id: step 0 again, with goal 1 again.
    let mut s = state(0, q0(), vec![1]);
    s.header = Some(wmra_proto::header_in("plant/main", 2));
    assert!(c.on_state(&s).is_empty(), "waits for the new run's plan");
    let mut r = plan_result(1, 0);
    r.header = Some(wmra_proto::header_in("planner/default", 2));
    let out = c.on_plan(&r);
    let cmd = commands(&out).remove(0);
    assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (0, 1, 1));
    assert_eq!(cmd.header.as_ref().map(|h| h.epoch), Some(2));
    assert!(cmd.latest_goal_rejected.is_none());
}

#[test]
fn reference_done_once_the_path_has_ended() {
    let mut c = controller();
    c.on_plan(&plan_result(1, 0));
    let out = c.on_state(&state(999, q0(), vec![]));
    assert!(!commands(&out)[0].reference_done);
    assert_eq!(commands(&out)[0].reference_end_t, Some(1.0));
    let out = c.on_state(&state(1000, q0(), vec![]));
    assert!(commands(&out)[0].reference_done);
}

#[test]
fn conflicting_plan_is_an_event_and_the_first_is_kept() {
    let mut c = controller();
    c.on_state(&state(0, q0(), vec![1]));
    c.on_plan(&plan_result(1, 0));
    // The goal's own planner, at its admission step, with another result.
    let mut other = plan_result(1, 0);
    if let Some(v1::plan_result::Outcome::Trajectory(t)) = &mut other.outcome {
        t.segments[0].duration *= 2.0;
    }
    let out = c.on_plan(&other);
    assert_eq!(events(&out)[0].code, "conflicting_plan");
    // At another step it is not the goal's result at all.
    let out = c.on_plan(&plan_result(1, 7));
    assert_eq!(events(&out)[0].code, "unaddressed_plan");
    assert_eq!(commands(&c.on_state(&state(3, q0(), vec![])))[0].goal_id, 1);
}

#[test]
fn huge_torque_is_published_with_one_warning() {
    let mut c = controller();
    let far = q0() + Vector5::new(1.0, 1.0, 1.0, 0.3, 0.0);
    c.on_plan(&plan_result(1, 0));
    let out = c.on_state(&state(1, far, vec![]));
    assert_eq!(commands(&out).len(), 1);
    let ev = events(&out);
    assert!(!ev.is_empty());
    assert!(ev.iter().all(|e| e.code == "effort_limit"));
    assert!(
        ev[0].message.contains("exceeds the effort limit"),
        "{}",
        ev[0].message
    );
    // Still over: no new warning.
    let out = c.on_state(&state(2, far, vec![]));
    assert!(events(&out).is_empty());
}

#[test]
fn extreme_but_finite_input_gives_an_error_event_not_a_panic() {
    let mut c = controller();
    let mut s = state(1, q0(), vec![]);
    s.qd = vec![1e300, -1e300, 1e300, 1e300];
    let out = c.on_state(&s);
    let ev = events(&out);
    assert!(commands(&out).is_empty());
    assert_eq!(ev[0].code, "nonfinite_torque");
    assert_eq!(ev[0].severity, v1::Severity::Error);
    assert!(c.last().is_none());
}

#[test]
fn a_service_that_joins_after_an_admission_waits_for_the_latest_goal_s_plan() {
    let mut c = controller();
    let mut s = state(500, q0(), vec![]);
    s.latest_goal = Some(v1::AdmittedGoal {
        goal_id: 3,
        planner: "default".into(),
        step: 100,
    });
    // It has not heard of goal 3: it waits (the run loop re-reads the history meanwhile).
    assert!(commands(&c.on_state(&s)).is_empty());
    assert_eq!(c.awaited().get(&3).map(|a| a.step), Some(100));
    let out = c.on_plan(&plan_result(3, 100));
    let cmd = commands(&out).remove(0);
    assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (500, 3, 3));
}
