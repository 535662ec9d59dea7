//! The plant's I/O-free core on its own: inputs in, outputs out, instants handed in (no Zenoh,
//! no clock read). Each rule the bus adapter and the fused run rely on: admission and the wait
//! for a planner, the torque verdict (ignored, refused with the safe hold, accepted), PAUSE,
//! re-sends after `peer_timeout`, giving up after `step_timeout`, the pause while no dynamics is
//! alive, realtime deadlines, injected faults, and the end.

use std::collections::BTreeSet;
use std::time::Duration;

use tokio::time::Instant;
use wmra_model::chain::Chain;
use wmra_plant::{Clock, ClockModeParam, Input, Output, OverrunParam, Params, Plant, StartParam};
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

const EPOCH: u64 = 7;

fn plant_with(params: Params) -> (Plant, Topics) {
    let topics = Topics::new("core").expect("run id");
    let clock = Clock::new(Chain::default(), params, EPOCH);
    (Plant::new(clock, topics.clone(), "main", false), topics)
}

fn params() -> Params {
    Params {
        start: StartParam::OnGoal,
        stop_at_rest: true,
        peer_timeout: 0.5,
        step_timeout: 2.0,
        ..Params::default()
    }
}

fn alive(topics: &Topics, planner: &str) -> BTreeSet<String> {
    BTreeSet::from([topics.alive(service::PLANNER, planner)])
}

fn codes(out: &[Output]) -> Vec<&str> {
    out.iter()
        .filter_map(|o| match o {
            Output::Event(e) => Some(e.code),
            _ => None,
        })
        .collect()
}

fn states(out: &[Output]) -> Vec<u64> {
    out.iter()
        .filter_map(|o| match o {
            Output::State(s) => Some(s.step),
            _ => None,
        })
        .collect()
}

fn phases(out: &[Output]) -> Vec<v1::ClockPhase> {
    out.iter()
        .filter_map(|o| match o {
            Output::Clock(c) => v1::ClockPhase::try_from(c.phase).ok(),
            _ => None,
        })
        .collect()
}

fn end(out: &[Output]) -> Option<&wmra_plant::Outcome> {
    match out.last() {
        Some(Output::End(o)) => Some(o),
        _ => None,
    }
}

/// A command for `step` of this run with `tau` (4 entries), naming goal 1 as the latest.
fn cmd(step: u64, tau: [f64; 4]) -> v1::TorqueCommand {
    v1::TorqueCommand {
        header: Some(wmra_proto::header_in("dynamics/main", EPOCH)),
        step,
        tau: tau.to_vec(),
        latest_goal_id: 1,
        ..Default::default()
    }
}

/// A plant with goal 1 admitted and sim time started at `t0`.
fn started(params: Params, t0: Instant) -> (Plant, Topics, Vec<Output>) {
    let (mut p, topics) = plant_with(params);
    p.on(t0, Input::Dynamics(&BTreeSet::from(["d".to_string()])));
    p.on(t0, Input::Planners(&alive(&topics, "default")));
    let out = p.on(
        t0,
        Input::Goal(Ok(wmra_testkit::goal("test", 1, [0.2, 0.3, 0.25]))),
    );
    assert_eq!(codes(&out), ["goal_admitted"]);
    assert!(!p.running(), "sim time starts when the adapter says so");
    let out = p.start(t0, false);
    (p, topics, out)
}

#[test]
fn start_publishes_running_then_the_admission_and_state_0() {
    let t0 = Instant::now();
    let (p, _, out) = started(params(), t0);
    assert_eq!(phases(&out), [v1::ClockPhase::Running]);
    assert!(
        matches!(&out[1], Output::Admission { planner, msg } if planner == "default" && msg.step == 0)
    );
    assert_eq!(states(&out), [0]);
    assert!(p.wants_torque());
    // Lockstep: the re-send deadline first.
    assert_eq!(p.next_deadline(), Some(t0 + Duration::from_millis(500)));
}

#[test]
fn a_torque_for_the_step_advances_one_for_another_step_is_ignored_an_absurd_one_gets_the_hold() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(params(), t0);
    let out = p.on(t0, Input::Torque(&cmd(5, [0.0; 4])));
    assert_eq!(codes(&out), ["torque_ignored"]);
    assert!(states(&out).is_empty());
    assert_eq!(p.clock().step(), 0);

    let hold = p.clock().hold_torque();
    let out = p.on(t0, Input::Torque(&cmd(0, [1e9, 0.0, 0.0, 0.0])));
    assert_eq!(codes(&out), ["torque_refused"]);
    assert_eq!(states(&out), [1]);
    let applied = match out.iter().find(|o| matches!(o, Output::State(_))) {
        Some(Output::State(s)) => s.applied_tau,
        _ => unreachable!(),
    };
    assert_eq!(
        applied.map(|v| v.as_slice()[..4].to_vec()),
        Some(hold.as_slice()[..4].to_vec())
    );

    let out = p.on(t0, Input::Torque(&cmd(1, [0.0, 0.1, 0.0, 0.0])));
    assert!(codes(&out).is_empty());
    assert_eq!(states(&out), [2]);
}

#[test]
fn pause_holds_an_accepted_torque_until_resume() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(params(), t0);
    let pause = v1::ClockControl {
        command: v1::ControlCommand::Pause as i32,
        ..Default::default()
    };
    assert_eq!(
        phases(&p.on(t0, Input::Control(pause))),
        [v1::ClockPhase::Paused]
    );
    let out = p.on(t0, Input::Torque(&cmd(0, [0.0; 4])));
    assert!(states(&out).is_empty(), "paused: no step");
    assert!(!p.wants_torque(), "the torque is kept");
    let resume = v1::ClockControl {
        command: v1::ControlCommand::Resume as i32,
        ..Default::default()
    };
    let out = p.on(t0, Input::Control(resume));
    assert_eq!(phases(&out), [v1::ClockPhase::Running]);
    assert_eq!(states(&out), [1]);
    let bad = v1::ClockControl {
        command: 9,
        ..Default::default()
    };
    assert_eq!(codes(&p.on(t0, Input::Control(bad))), ["control_refused"]);
}

#[test]
fn no_torque_resends_the_state_after_peer_timeout_and_gives_up_after_step_timeout() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(params(), t0);
    assert!(p
        .on(t0 + Duration::from_millis(499), Input::Tick)
        .is_empty());
    let out = p.on(t0 + Duration::from_millis(500), Input::Tick);
    assert_eq!(codes(&out), ["torque_timeout"]);
    assert_eq!(states(&out), [0]);
    assert_eq!(p.next_deadline(), Some(t0 + Duration::from_millis(1000)));
    let out = p.on(t0 + Duration::from_secs(2), Input::Tick);
    assert_eq!(codes(&out), ["run_abandoned"]);
    assert_eq!(phases(&out), [v1::ClockPhase::Finished]);
    let o = end(&out).expect("the run ends");
    assert!(!o.success);
    assert!(o.reason.contains("step_timeout = 2 s"), "{}", o.reason);
    assert!(o.reason.contains("dynamics alive: [\"d\"]"), "{}", o.reason);
    assert!(p.on(t0 + Duration::from_secs(3), Input::Tick).is_empty());
}

#[test]
fn sim_time_pauses_while_no_dynamics_is_alive_and_resumes_with_the_state_again() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(params(), t0);
    let out = p.on(t0, Input::Dynamics(&BTreeSet::new()));
    assert_eq!(codes(&out), ["peer_lost"]);
    assert_eq!(phases(&out), [v1::ClockPhase::Paused]);
    // Paused: the re-send deadline passes quietly.
    assert!(p
        .on(t0 + Duration::from_millis(600), Input::Tick)
        .is_empty());
    let t1 = t0 + Duration::from_millis(700);
    let out = p.on(t1, Input::Dynamics(&BTreeSet::from(["d".to_string()])));
    assert_eq!(codes(&out), ["peer_back"]);
    assert_eq!(phases(&out), [v1::ClockPhase::Running]);
    assert_eq!(states(&out), [0]);
    assert_eq!(p.next_deadline(), Some(t1 + Duration::from_millis(500)));
}

#[test]
fn a_goal_waits_for_its_planner_and_is_refused_after_planner_timeout() {
    let t0 = Instant::now();
    let (mut p, topics) = plant_with(Params {
        planner_timeout: 1.0,
        ..params()
    });
    let mut g = wmra_testkit::goal("test", 1, [0.2, 0.3, 0.25]);
    g.planner = "slow".to_string();
    assert!(p.on(t0, Input::Goal(Ok(g.clone()))).is_empty());
    assert!(p.has_waiting_goals());
    assert_eq!(codes(&p.on(t0, Input::Goal(Ok(g)))), ["goal_refused"]);
    let out = p.on(t0, Input::Planners(&alive(&topics, "slow")));
    assert_eq!(codes(&out), ["goal_admitted"]);
    assert!(p.clock().has_goals());

    let mut late = wmra_testkit::goal("test", 2, [0.2, 0.3, 0.25]);
    late.planner = "gone".to_string();
    p.on(t0, Input::Goal(Ok(late)));
    assert_eq!(p.next_deadline(), Some(t0 + Duration::from_secs(1)));
    let out = p.on(t0 + Duration::from_secs(1), Input::Tick);
    assert_eq!(codes(&out), ["goal_refused"]);
    let Output::Event(e) = &out[0] else {
        unreachable!()
    };
    assert!(e.message.contains("planner_timeout = 1 s"), "{}", e.message);
    assert!(
        e.message.contains("\"slow\""),
        "names the planners alive: {}",
        e.message
    );
}

#[test]
fn at_most_64_goals_wait_for_planners_and_one_more_is_refused_naming_the_bound() {
    let t0 = Instant::now();
    let (mut p, _) = plant_with(params());
    for id in 1..=64 {
        let mut g = wmra_testkit::goal("test", id, [0.2, 0.3, 0.25]);
        g.planner = "nobody".to_string();
        assert!(p.on(t0, Input::Goal(Ok(g))).is_empty(), "goal {id} waits");
    }
    let mut g = wmra_testkit::goal("test", 65, [0.2, 0.3, 0.25]);
    g.planner = "nobody".to_string();
    let out = p.on(t0, Input::Goal(Ok(g)));
    assert_eq!(codes(&out), ["goal_refused"]);
    let Output::Event(e) = &out[0] else {
        unreachable!()
    };
    assert!(
        e.message.contains("at most 64 wait at once"),
        "{}",
        e.message
    );
}

#[test]
fn undecodable_and_invalid_goals_are_refused_naming_why() {
    let t0 = Instant::now();
    let (mut p, _) = plant_with(params());
    let out = p.on(
        t0,
        Input::Goal(Err(
            wmra_proto::decode::<v1::Goal>(b"\xff\xff").expect_err("garbage")
        )),
    );
    assert_eq!(out.len(), 1);
    let mut g = wmra_testkit::goal("test", 1, [0.2, 0.3, 0.25]);
    g.duration = Some(-1.0);
    let out = p.on(t0, Input::Goal(Ok(g)));
    assert_eq!(codes(&out), ["goal_refused"]);
    assert!(!p.clock().has_goals());
}

#[test]
fn realtime_steps_at_each_deadline_holding_the_last_torque_when_one_is_missed() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(
        Params {
            mode: ClockModeParam::Realtime,
            ..params()
        },
        t0,
    );
    let dt = Duration::from_secs_f64(p.clock().params().dt);
    assert_eq!(p.next_deadline(), Some(t0 + dt));
    let out = p.on(t0, Input::Torque(&cmd(0, [0.0, 0.1, 0.0, 0.0])));
    assert!(
        states(&out).is_empty(),
        "realtime steps at the deadline, not on the torque"
    );
    let out = p.on(t0 + dt, Input::Tick);
    assert_eq!(states(&out), [1]);
    // No torque for step 1: missed, the last one held.
    let out = p.on(t0 + 2 * dt, Input::Tick);
    assert_eq!(codes(&out), ["deadline_missed"]);
    assert_eq!(
        phases(&out),
        [v1::ClockPhase::Running],
        "the first miss is in a status"
    );
    let Some(Output::State(s)) = out.iter().find(|o| matches!(o, Output::State(_))) else {
        panic!("state 2: {out:?}")
    };
    assert_eq!(
        s.applied_tau.map(|v| v.as_slice()[..4].to_vec()),
        Some(vec![0.0, 0.1, 0.0, 0.0])
    );
    assert_eq!(p.clock().missed_deadlines(), 1);
}

#[test]
fn a_realtime_run_past_max_lag_ends_naming_the_lag_and_the_step() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(
        Params {
            mode: ClockModeParam::Realtime,
            max_lag: 0.05,
            ..params()
        },
        t0,
    );
    let dt = Duration::from_secs_f64(p.clock().params().dt);
    p.on(t0, Input::Torque(&cmd(0, [0.0; 4])));
    // On time (within max_lag: 40 ms late), then 60 ms late.
    let out = p.on(t0 + dt + Duration::from_millis(40), Input::Tick);
    assert_eq!(states(&out), [1]);
    p.on(t0 + dt, Input::Torque(&cmd(1, [0.0; 4])));
    let out = p.on(t0 + 2 * dt + Duration::from_millis(60), Input::Tick);
    assert_eq!(codes(&out), ["realtime_overrun"]);
    let o = end(&out).expect("the run ends");
    assert!(!o.success);
    assert_eq!(o.last_step, 1);
    assert!(
        o.reason.contains(
            "step 1 (t = 0.001000 s) is 0.0600 s behind the wall clock, beyond max_lag = 0.05 s"
        ),
        "{}",
        o.reason
    );
    assert!(o.reason.contains("max lag 0.0600 s"), "{}", o.reason);
    assert_eq!(o.max_lag, Some(0.06));
    assert!(
        o.realtime_factor.is_some_and(|f| f > 0.0 && f < 1.0),
        "{o:?}"
    );
    assert_eq!(phases(&out), [v1::ClockPhase::Finished]);
}

#[test]
fn a_realtime_run_past_max_lag_goes_on_in_lockstep_when_asked_and_says_so() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(
        Params {
            mode: ClockModeParam::Realtime,
            max_lag: 0.05,
            on_overrun: OverrunParam::Lockstep,
            max_steps: 3,
            ..params()
        },
        t0,
    );
    let dt = Duration::from_secs_f64(p.clock().params().dt);
    p.on(t0, Input::Torque(&cmd(0, [0.0; 4])));
    // Step 0 completes 100 ms late with its torque in: the run falls back, step 1 begins.
    let late = t0 + dt + Duration::from_millis(100);
    let out = p.on(late, Input::Tick);
    assert_eq!(codes(&out), ["realtime_overrun"]);
    assert_eq!(states(&out), [1]);
    let status = out
        .iter()
        .find_map(|o| match o {
            Output::Clock(c) => Some(c.clone()),
            _ => None,
        })
        .expect("a status says it");
    assert_eq!(status.mode, v1::ClockMode::Lockstep as i32);
    assert!(
        status.reason.contains("in lockstep from step 0"),
        "{}",
        status.reason
    );
    // Lockstep now: the next instant due is the re-send after peer_timeout, not a step
    // deadline, and each torque steps the run at once.
    assert_eq!(p.next_deadline(), Some(late + Duration::from_millis(500)));
    let out = p.on(late, Input::Torque(&cmd(1, [0.0; 4])));
    assert_eq!(states(&out), [2]);
    let mut k = 2;
    let out = loop {
        let out = p.on(late, Input::Torque(&cmd(k, [0.0; 4])));
        if end(&out).is_some() || k > 10 {
            break out;
        }
        k += 1;
    };
    let o = end(&out).expect("max_steps ends it");
    assert_eq!(o.fell_back_at, Some(0));
    assert!(
        o.reason
            .contains("in lockstep from step 0 (max_lag exceeded)"),
        "{}",
        o.reason
    );
    assert!(o.reason.contains("real-time factor"), "{}", o.reason);
}

#[test]
fn injected_faults_drop_and_delay_as_scheduled_and_say_so() {
    let t0 = Instant::now();
    let script = wmra_plant::faults::FaultScript::parse(
        "seed = 1\n[[fault]]\nstep = 1\nkind = \"drop\"\ntarget = \"state\"\n\n[[fault]]\nstep = 1\nkind = \"delay\"\ntarget = \"torque\"\nms = 30\n\n[[fault]]\nstep = 2\nkind = \"drop\"\ntarget = \"torque\"\n",
    )
    .expect("fault script");
    let (mut p, _, _) = started(
        Params {
            faults: script.plant_side(),
            ..params()
        },
        t0,
    );
    let out = p.on(t0, Input::Torque(&cmd(0, [0.0; 4])));
    assert_eq!(codes(&out), ["fault_injected"]);
    assert!(states(&out).is_empty(), "state 1 dropped");
    // The re-send brings it.
    let out = p.on(t0 + Duration::from_millis(500), Input::Tick);
    assert_eq!(states(&out), [1]);
    let out = p.on(t0, Input::Torque(&cmd(1, [0.0; 4])));
    assert_eq!(codes(&out), ["fault_injected"]);
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Sleep(d) if *d == Duration::from_millis(30))));
    assert_eq!(states(&out), [2]);
    let out = p.on(t0, Input::Torque(&cmd(2, [0.0; 4])));
    assert_eq!(
        codes(&out),
        ["fault_injected"],
        "the first command of step 2 is dropped"
    );
    assert!(p.wants_torque());
    assert_eq!(states(&p.on(t0, Input::Torque(&cmd(2, [0.0; 4])))), [3]);
}

#[test]
fn a_stop_ends_the_run_after_the_torque_of_the_step_and_shutdown_names_the_phase() {
    let t0 = Instant::now();
    let (mut p, _, _) = started(params(), t0);
    let stop = v1::ClockControl {
        command: v1::ControlCommand::Stop as i32,
        ..Default::default()
    };
    assert!(p.on(t0, Input::Control(stop)).is_empty());
    let out = p.on(t0, Input::Torque(&cmd(0, [0.0; 4])));
    assert_eq!(phases(&out), [v1::ClockPhase::Finished]);
    let o = end(&out).expect("ended");
    assert!(
        o.success && o.reason == "stopped by a STOP command",
        "{o:?}"
    );

    let (mut q, _) = plant_with(params());
    assert_eq!(q.shutdown().reason, "shutdown before the first goal");
    let (mut r, _, _) = started(params(), t0);
    assert_eq!(r.shutdown().reason, "shutdown");
}
