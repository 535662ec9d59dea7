//! The bridge's I/O-free core on its own: payloads in, lines, Events, history fetches and the
//! end out, instants handed in (no Zenoh, no Rerun, the record written to memory).

use std::time::Duration;

use tokio::time::Instant;
use wmra_bridge::core::{Core, Ending, Input, Output, Timing};
use wmra_bridge::{parse_lines, Recorder};
use wmra_bus::Answers;
use wmra_proto::topics::Topics;
use wmra_proto::v1;

const EPOCH: u64 = 3;

fn timing() -> Timing {
    Timing {
        finish_timeout: Duration::from_secs(2),
        linger: Duration::from_millis(100),
        idle: Duration::from_secs(1),
        refetch: Duration::from_millis(250),
    }
}

fn core(t0: Instant) -> Core<Vec<u8>> {
    let topics = Topics::new("core").expect("run id");
    Core::new(
        topics,
        4,
        timing(),
        Recorder::new(Some(Vec::new()), 10_000),
        false,
        1,
        t0,
    )
}

fn state_in(k: u64, epoch: u64) -> v1::JointState {
    v1::JointState {
        header: Some(wmra_proto::header_in("plant/main", epoch)),
        step: k,
        t: k as f64 * 1e-3,
        q: vec![0.1 * k as f64, 0.2, 0.3, 0.0],
        qd: vec![0.0; 4],
        tool: Some(wmra_proto::check::to_vec3([0.1, 0.2, 0.3])),
        ..Default::default()
    }
}

fn state(k: u64) -> Input {
    Input::State(Ok(state_in(k, EPOCH)))
}

fn torque(k: u64) -> Input {
    Input::Torque(Ok(v1::TorqueCommand {
        header: Some(wmra_proto::header_in("dynamics/main", EPOCH)),
        step: k,
        tau: vec![k as f64, 0.0, 0.0, 0.0],
        ..Default::default()
    }))
}

fn finished(k: u64) -> Input {
    finished_with(k, true, Vec::new())
}

/// FINISHED at step `k` with `success` and the torque the plant accepted for it.
fn finished_with(k: u64, success: bool, final_tau: Vec<f64>) -> Input {
    Input::Clock(Ok(v1::ClockStatus {
        header: Some(wmra_proto::header_in("plant/main", EPOCH)),
        phase: v1::ClockPhase::Finished as i32,
        step: k,
        success,
        reason: "goal 1 reached".into(),
        final_tau,
        ..Default::default()
    }))
}

/// A core that has states 0 and 1 and the torque of step 0.
fn with_two_states(t0: Instant) -> Core<Vec<u8>> {
    let mut c = core(t0);
    on(&mut c, t0, state(0));
    on(&mut c, t0, torque(0));
    on(&mut c, t0, state(1));
    c
}

/// The answers of a history query that every plant answered.
fn history(ok: Vec<v1::StateHistory>) -> Input {
    Input::History(Ok(Answers {
        ok,
        refused: Vec::new(),
        complete: true,
    }))
}

fn on(c: &mut Core<Vec<u8>>, now: Instant, input: Input) -> Vec<Output> {
    c.on(now, input).expect("writing to memory")
}

fn fetches(out: &[Output]) -> Vec<u64> {
    out.iter()
        .filter_map(|o| match o {
            Output::Fetch { from } => Some(*from),
            _ => None,
        })
        .collect()
}

fn ending(out: &[Output]) -> Option<&Ending> {
    match out.last() {
        Some(Output::End(e)) => Some(e),
        _ => None,
    }
}

fn lines(c: &mut Core<Vec<u8>>, through: Option<u64>) -> Vec<wmra_bridge::Line> {
    let (_, w) = c.close(through).expect("close");
    parse_lines(&String::from_utf8(w.expect("the writer")).expect("utf-8")).expect("JSONL")
}

#[test]
fn a_run_is_recorded_line_by_line_and_ends_after_finished_and_linger() {
    let t0 = Instant::now();
    let mut c = core(t0);
    for k in 0..3 {
        on(&mut c, t0, state(k));
        on(&mut c, t0, torque(k));
    }
    let out = on(&mut c, t0, finished(2));
    assert!(ending(&out).is_none(), "it lingers first");
    assert_eq!(c.next_deadline(), Some(t0 + Duration::from_millis(100)));
    let out = on(&mut c, t0 + Duration::from_millis(100), Input::Tick);
    let e = ending(&out).expect("the end after linger");
    assert_eq!((e.through, e.finished, e.success), (Some(2), true, true));
    let l = lines(&mut c, e.through);
    assert_eq!(l.iter().map(|l| l.step).collect::<Vec<_>>(), [0, 1, 2]);
    assert_eq!(l[2].tau.as_slice()[0], 2.0);
}

#[test]
fn another_epoch_is_left_out_and_garbage_refused_naming_the_key() {
    let t0 = Instant::now();
    let mut c = core(t0);
    on(&mut c, t0, state(0));
    on(&mut c, t0, Input::State(Ok(state_in(1, EPOCH + 1))));
    assert_eq!(c.counts().other_epoch, 1);
    let bad = wmra_proto::decode::<v1::JointState>(b"\xff\xff").expect_err("garbage");
    let out = on(&mut c, t0, Input::State(Err(bad)));
    let Some(Output::Event(e)) = out.first() else {
        panic!("a refusal: {out:?}")
    };
    assert!(
        e.message.contains("wmra/core/record/state"),
        "{}",
        e.message
    );
    assert_eq!(c.counts().refused, 1);
}

#[test]
fn a_state_two_steps_ahead_asks_the_history_once_per_refetch_interval() {
    let t0 = Instant::now();
    let mut c = core(t0);
    on(&mut c, t0, state(0));
    on(&mut c, t0, torque(0));
    let next = c.recorder().next_step().expect("a line is next");
    let out = on(&mut c, t0, state(3));
    assert_eq!(fetches(&out), [next], "from the next line on");
    // Its answers are not in: no second fetch.
    assert!(fetches(&on(&mut c, t0, state(4))).is_empty());
    let answer = v1::StateHistory {
        header: Some(wmra_proto::header_in("plant/main", EPOCH)),
        oldest: 0,
        steps: (next..=2)
            .map(|k| v1::PlantStep {
                state: Some(state_in(k, EPOCH)),
                tau: vec![k as f64, 0.0, 0.0, 0.0],
            })
            .collect(),
        finished: None,
    };
    let out = on(&mut c, t0, history(vec![answer]));
    assert!(fetches(&out).is_empty(), "nothing is missing now");
    assert_eq!(c.recorder().next_step(), Some(3));
}

#[test]
fn a_history_that_no_longer_holds_the_next_step_is_fatal() {
    let t0 = Instant::now();
    let mut c = core(t0);
    on(&mut c, t0, state(0));
    on(&mut c, t0, torque(0));
    let next = c.recorder().next_step().expect("a line is next");
    let out = on(&mut c, t0, state(5));
    assert_eq!(fetches(&out), [next]);
    let answer = v1::StateHistory {
        header: Some(wmra_proto::header_in("plant/main", EPOCH)),
        oldest: 4,
        ..Default::default()
    };
    let out = on(&mut c, t0, history(vec![answer]));
    let e = ending(&out).expect("the end");
    let why = e.fatal.as_deref().expect("fatal");
    assert!(
        why.contains(&format!("needs step {next}")) && why.contains("starts at step 4"),
        "{why}"
    );
}

#[test]
fn lines_missing_after_finished_get_one_fetch_then_the_end_with_what_is_there() {
    let t0 = Instant::now();
    let mut c = with_two_states(t0);
    // Step 1's torque never comes, nor its applied_tau.
    let out = on(&mut c, t0, finished_with(2, false, Vec::new()));
    assert!(ending(&out).is_none());
    assert_eq!(c.next_deadline(), Some(t0 + Duration::from_secs(2)));
    let t1 = t0 + Duration::from_secs(2);
    let next = c.recorder().next_step().expect("a line is missing");
    let out = on(&mut c, t1, Input::Tick);
    assert_eq!(fetches(&out), [next], "the history is asked once");
    on(&mut c, t1, history(Vec::new()));
    let out = on(&mut c, t1 + Duration::from_secs(2), Input::Tick);
    let e = ending(&out).expect("the end");
    assert_eq!(e.through, Some(2));
    assert!(e.finished);
}

#[test]
fn the_final_tau_of_finished_completes_the_last_line() {
    let t0 = Instant::now();
    let mut c = with_two_states(t0);
    let out = on(&mut c, t0, finished_with(1, true, vec![9.0, 0.0, 0.0, 0.0]));
    assert!(ending(&out).is_none());
    let out = on(&mut c, t0 + Duration::from_millis(100), Input::Tick);
    assert!(ending(&out).is_some());
    let l = lines(&mut c, Some(1));
    assert_eq!(l.len(), 2);
    assert_eq!(l[1].tau.as_slice()[0], 9.0);
}

#[test]
fn a_second_of_silence_asks_the_history_and_shutdown_ends_at_once() {
    let t0 = Instant::now();
    let mut c = core(t0);
    assert_eq!(c.next_deadline(), None, "no run yet: nothing to wait for");
    on(&mut c, t0, state(0));
    assert_eq!(c.next_deadline(), Some(t0 + Duration::from_secs(1)));
    let out = on(&mut c, t0 + Duration::from_secs(1), Input::Tick);
    assert_eq!(fetches(&out), [0]);
    let out = on(&mut c, t0, Input::Shutdown);
    let e = ending(&out).expect("the end");
    assert_eq!((e.finished, e.reason.as_str()), (false, "shutdown"));
    assert!(on(&mut c, t0, state(1)).is_empty(), "nothing after the end");
}
