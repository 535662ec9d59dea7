//! The recorder's rules alone (no bus): pairing in any order, late join, duplicates and
//! conflicts, gaps, the real-time hold, refused torques filled by the plant's applied torque.

use wmra_bridge::recorder::*;

fn state(step: u64) -> StateRec {
    let x = step as f64;
    StateRec {
        step,
        t: x * 1e-3,
        q: [0.1 * x, 0.2, 0.3, 0.4].into(),
        qd: [0.0, -0.0, 1e-300, std::f64::consts::PI].into(),
        tool: None,
    }
}

fn torque(step: u64) -> TorqueRec {
    TorqueRec {
        step,
        tau: [step as f64, 0.1 + 0.2, -1.5e-17, 9.81].into(),
        feedforward: None,
        feedback: None,
        q_ref: None,
        qd_ref: None,
        goal_id: 0,
    }
}

fn lines(rec: Recorder<Vec<u8>>) -> Vec<Line> {
    let bytes = rec.into_inner().expect("output");
    parse_lines(std::str::from_utf8(&bytes).expect("utf8")).expect("parses")
}

#[test]
fn the_plants_applied_torque_fills_a_command_that_never_came() {
    let mut rec = Recorder::new(Some(Vec::new()), 1000);
    let mut seen = Vec::new();
    let mut done = |r: &StepRecord| seen.push(r.state.step);
    rec.on_state(state(0), &mut done).expect("io");
    rec.on_torque(torque(0), &mut done).expect("io");
    // The command for step 1 is lost (its sender was killed); state 2 says what was held.
    rec.on_state(state(1), &mut done).expect("io");
    rec.on_applied(1, torque(1).tau, &mut done).expect("io");
    rec.on_state(state(2), &mut done).expect("io");
    // The lost command turning up late, or the plant repeating a known one, changes nothing.
    rec.on_torque(torque(1), &mut done).expect("io");
    rec.on_applied(0, torque(0).tau, &mut done).expect("io");
    rec.on_torque(torque(2), &mut done).expect("io");
    rec.finish(2, &mut done).expect("io");
    assert!(rec.take_notices().is_empty(), "no conflict, no gap");
    assert_eq!(seen, vec![0, 1, 2]);
    let got = lines(rec);
    assert!(got[1].tau.same_bits(&torque(1).tau));
}

#[test]
fn a_state_that_overtakes_the_command_it_answered_waits_for_its_parts() {
    let mut rec = Recorder::new(Some(Vec::new()), 1000);
    let mut parts = Vec::new();
    let mut done = |r: &StepRecord| parts.push((r.state.step, r.torque.q_ref));
    let with_parts = |k: u64| {
        let mut t = torque(k);
        t.q_ref = Some([k as f64, 0.5, 0.25, 0.125].into());
        t
    };
    rec.on_state(state(0), &mut done).expect("io");
    // State 1 (with the torque the plant applied over step 0) overtakes command 0.
    rec.on_applied(0, torque(0).tau, &mut done).expect("io");
    rec.on_state(state(1), &mut done).expect("io");
    assert_eq!(rec.steps_written(), 0, "line 0 waits for command 0's parts");
    rec.on_torque(with_parts(0), &mut done).expect("io");
    assert_eq!(rec.steps_written(), 1);
    // Command 1 never reaches the bridge: state 3 says it is not coming.
    rec.on_applied(1, torque(1).tau, &mut done).expect("io");
    rec.on_state(state(2), &mut done).expect("io");
    assert_eq!(rec.steps_written(), 1, "line 1 still waits");
    rec.on_applied(2, torque(2).tau, &mut done).expect("io");
    rec.on_state(state(3), &mut done).expect("io");
    assert_eq!(
        rec.steps_written(),
        2,
        "state 3 ends the wait for command 1"
    );
    // Command 2 is refused (invalid): nothing to wait for once the plant's word is in.
    rec.on_refused(3, &mut done).expect("io");
    rec.on_applied(3, [0.0; 4].into(), &mut done).expect("io");
    rec.on_torque(with_parts(2), &mut done).expect("io");
    rec.on_state(state(4), &mut done).expect("io");
    assert_eq!(
        rec.steps_written(),
        4,
        "line 3 is the plant's hold, written at once"
    );
    rec.on_torque(with_parts(4), &mut done).expect("io");
    rec.finish(4, &mut done).expect("io");
    assert!(rec.take_notices().is_empty(), "no conflict, no gap");
    assert_eq!(
        parts,
        vec![
            (0, with_parts(0).q_ref),
            (1, None),
            (2, with_parts(2).q_ref),
            (3, None),
            (4, with_parts(4).q_ref),
        ]
    );
    let got = lines(rec);
    assert_eq!(got[3].tau, [0.0; 4]);
}

#[test]
fn pairs_out_of_order_and_ignores_duplicates() {
    let mut rec = Recorder::new(Some(Vec::new()), 1000);
    let mut seen = Vec::new();
    let mut done = |r: &StepRecord| seen.push(r.state.step);
    rec.on_torque(torque(0), &mut done).expect("io");
    rec.on_state(state(0), &mut done).expect("io");
    rec.on_state(state(1), &mut done).expect("io");
    rec.on_state(state(1), &mut done).expect("io");
    rec.on_state(state(2), &mut done).expect("io");
    rec.on_torque(torque(2), &mut done).expect("io");
    rec.on_torque(torque(1), &mut done).expect("io");
    rec.on_torque(torque(1), &mut done).expect("io");
    rec.on_state(state(0), &mut done).expect("io");
    rec.finish(2, &mut done).expect("io");
    assert!(rec.take_notices().is_empty());
    assert_eq!(seen, vec![0, 1, 2]);
    let got = lines(rec);
    assert_eq!(got.len(), 3);
    for (k, l) in got.iter().enumerate() {
        let want = StepRecord {
            state: state(k as u64),
            torque: torque(k as u64),
        }
        .line();
        // Bit-exact round trip.
        for (a, b) in
            l.q.iter()
                .chain(&l.qd)
                .chain(&l.tau)
                .zip(want.q.iter().chain(&want.qd).chain(&want.tau))
        {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!(l.t.to_bits(), want.t.to_bits());
    }
}

#[test]
fn exact_text() {
    let mut rec = Recorder::new(Some(Vec::new()), 10);
    let mut done = |_: &StepRecord| {};
    rec.on_state(state(1), &mut done).expect("io");
    rec.on_torque(torque(1), &mut done).expect("io");
    // The last step: no state after it says what the plant applied; finish writes it.
    assert_eq!(rec.steps_written(), 0);
    rec.finish(1, &mut done).expect("io");
    let text = String::from_utf8(rec.into_inner().expect("out")).expect("utf8");
    assert_eq!(
        text,
        "{\"step\":1,\"t\":0.001,\"q\":[0.1,0.2,0.3,0.4],\"qd\":[0.0,-0.0,1e-300,3.141592653589793],\
         \"tau\":[1.0,0.30000000000000004,-1.5e-17,9.81]}\n"
    );
}

#[test]
fn the_torque_the_plant_applied_is_recorded_not_the_first_heard() {
    let mut rec = Recorder::new(Some(Vec::new()), 1000);
    let mut parts = Vec::new();
    let mut done = |r: &StepRecord| parts.push(r.torque.feedforward);
    let mut real = torque(0);
    real.feedforward = Some([1.0, 2.0, 3.0, 4.0].into());
    let mut stranger = torque(0);
    stranger.tau = [99.0, 0.0, 0.0, 0.0].into();
    rec.on_state(state(0), &mut done).expect("io");
    // A stranger's command for step 0 arrives first, then the real one.
    rec.on_torque(stranger, &mut done).expect("io");
    rec.on_torque(real, &mut done).expect("io");
    assert_eq!(rec.steps_written(), 0, "waits for what the plant applied");
    // JointState 1 says the plant applied the real one.
    rec.on_applied(0, real.tau, &mut done).expect("io");
    rec.on_state(state(1), &mut done).expect("io");
    // Step 1: only a stranger's command, and the plant applied something else (its hold).
    let mut other = torque(1);
    other.tau = [5.0; 4].into();
    rec.on_torque(other, &mut done).expect("io");
    rec.on_applied(1, [0.5; 4].into(), &mut done).expect("io");
    rec.on_state(state(2), &mut done).expect("io");
    rec.on_torque(torque(2), &mut done).expect("io");
    rec.finish(2, &mut done).expect("io");
    assert_eq!(
        rec.take_notices(),
        vec![Notice::TorqueConflict { step: 0 }],
        "the conflict is reported"
    );
    assert_eq!(
        parts,
        vec![real.feedforward, None, None],
        "matching command's parts"
    );
    let got = lines(rec);
    assert_eq!(got[0].tau, real.tau);
    assert_eq!(got[1].tau, [0.5; 4]);
    assert_eq!(
        got[2].tau,
        torque(2).tau,
        "the last step keeps the command heard"
    );
}

#[test]
fn conflicts_are_reported_first_kept() {
    let mut rec = Recorder::new(Some(Vec::new()), 10);
    let mut done = |_: &StepRecord| {};
    rec.on_state(state(0), &mut done).expect("io");
    let mut other = torque(0);
    rec.on_torque(torque(0), &mut done).expect("io");
    other.tau[0] = 42.0;
    rec.on_torque(other, &mut done).expect("io");
    // Without the plant's word (the last step), the first heard is kept.
    rec.finish(0, &mut done).expect("io");
    let notices = rec.take_notices();
    assert_eq!(notices, vec![Notice::TorqueConflict { step: 0 }]);
    assert_eq!(lines(rec)[0].tau[0], 0.0);
}

#[test]
fn late_join_starts_at_first_state() {
    let mut rec = Recorder::new(Some(Vec::new()), 10);
    let mut done = |_: &StepRecord| {};
    rec.on_torque(torque(4), &mut done).expect("io");
    rec.on_torque(torque(5), &mut done).expect("io");
    rec.on_state(state(5), &mut done).expect("io");
    rec.on_state(state(6), &mut done).expect("io");
    rec.on_torque(torque(6), &mut done).expect("io");
    rec.finish(6, &mut done).expect("io");
    let steps: Vec<u64> = lines(rec).iter().map(|l| l.step).collect();
    assert_eq!(steps, vec![5, 6]);
}

#[test]
fn finish_reports_gaps_and_keeps_order() {
    let mut rec = Recorder::new(Some(Vec::new()), 100);
    let mut done = |_: &StepRecord| {};
    for k in 0..6 {
        rec.on_state(state(k), &mut done).expect("io");
    }
    for k in [0, 1, 4, 5] {
        rec.on_torque(torque(k), &mut done).expect("io");
    }
    assert_eq!(rec.steps_written(), 2);
    rec.finish(5, &mut done).expect("io");
    assert_eq!(
        rec.take_notices(),
        vec![Notice::Gap {
            from: 2,
            to: 3,
            missing: "TorqueCommand"
        }]
    );
    assert!(rec.done_through(5));
    let steps: Vec<u64> = lines(rec).iter().map(|l| l.step).collect();
    assert_eq!(steps, vec![0, 1, 4, 5]);
}

#[test]
fn finish_with_trailing_gap() {
    let mut rec = Recorder::new(Some(Vec::new()), 100);
    let mut done = |_: &StepRecord| {};
    for k in 0..3 {
        rec.on_state(state(k), &mut done).expect("io");
    }
    rec.on_torque(torque(0), &mut done).expect("io");
    rec.finish(2, &mut done).expect("io");
    assert_eq!(
        rec.take_notices(),
        vec![Notice::Gap {
            from: 1,
            to: 2,
            missing: "TorqueCommand"
        }]
    );
    assert!(rec.done_through(2));
    assert_eq!(lines(rec).len(), 1);
}

#[test]
fn realtime_holds_the_latest_torque() {
    let mut rec = Recorder::new(Some(Vec::new()), 100);
    rec.set_realtime(true);
    let mut done = |_: &StepRecord| {};
    rec.on_state(state(0), &mut done).expect("io");
    rec.on_torque(torque(0), &mut done).expect("io");
    rec.on_state(state(1), &mut done).expect("io");
    rec.on_state(state(2), &mut done).expect("io");
    // Torque 1 missed its deadline: state 3 arrives, step 1 is written with torque 0.
    rec.on_state(state(3), &mut done).expect("io");
    rec.on_torque(torque(2), &mut done).expect("io");
    assert_eq!(rec.take_notices(), vec![Notice::Held { step: 1, from: 0 }]);
    let got = lines(rec);
    assert_eq!(
        got.iter().map(|l| l.step).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    assert_eq!(got[1].tau, torque(0).tau);
}

#[test]
fn refused_torque_is_given_up_once_the_plant_moves_on() {
    let mut rec = Recorder::new(Some(Vec::new()), 100);
    let mut done = |_: &StepRecord| {};
    rec.on_state(state(0), &mut done).expect("io");
    rec.on_torque(torque(0), &mut done).expect("io");
    rec.on_state(state(1), &mut done).expect("io");
    rec.on_refused(1, &mut done).expect("io");
    assert_eq!(rec.steps_written(), 1);
    rec.on_state(state(2), &mut done).expect("io");
    rec.on_torque(torque(2), &mut done).expect("io");
    rec.finish(2, &mut done).expect("io");
    let n = rec.take_notices();
    assert_eq!(n.len(), 1);
    assert_eq!(n[0].code(), "recording_gap");
    let steps: Vec<u64> = lines(rec).iter().map(|l| l.step).collect();
    assert_eq!(steps, vec![0, 2]);
}

#[test]
fn overflow_skips_oldest() {
    let mut rec = Recorder::new(Some(Vec::new()), 3);
    let mut done = |_: &StepRecord| {};
    for k in 0..3 {
        rec.on_state(state(k), &mut done).expect("io");
    }
    rec.on_torque(torque(1), &mut done).expect("io");
    rec.on_torque(torque(2), &mut done).expect("io");
    assert_eq!(rec.steps_written(), 0);
    // A fourth incomplete step: step 0 (its torque never came) is given up.
    rec.on_state(state(3), &mut done).expect("io");
    assert_eq!(rec.steps_written(), 2);
    rec.on_torque(torque(3), &mut done).expect("io");
    rec.on_state(state(4), &mut done).expect("io");
    rec.on_torque(torque(4), &mut done).expect("io");
    rec.finish(4, &mut done).expect("io");
    let notices = rec.take_notices();
    assert_eq!(
        notices,
        vec![Notice::Gap {
            from: 0,
            to: 0,
            missing: "TorqueCommand"
        }]
    );
    assert_eq!(lines(rec).len(), 4);
}
