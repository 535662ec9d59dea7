//! The JSONL recorder over loopback Zenoh: states and torques out of order and duplicated,
//! FINISHED before the last torque; the file must hold exactly one line per step, in order.

mod common;

use common::*;
use wmra_bridge::Params;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jsonl_is_exact_in_order_and_without_duplicates() {
    let mut rig = Rig::new("bridge-rec").await;
    let tmp_path = TempFile::new("run.jsonl");
    let path = tmp_path.path();
    let cfg = rig.config(Params::default(), Some(path.clone()));
    let h = rig.start(cfg, None).await;

    // Torque 0 overtakes state 0; state 1 is re-sent (plant timeout) and answered twice;
    // state 3 overtakes torque 2; an old state is re-sent late; FINISHED overtakes torque 4.
    rig.put_torque(&torque(&rig, 0)).await;
    rig.put_state(&state(&rig, 0)).await;
    rig.put_state(&state(&rig, 1)).await;
    rig.put_state(&state(&rig, 1)).await;
    rig.put_torque(&torque(&rig, 1)).await;
    rig.put_torque(&torque(&rig, 1)).await;
    rig.put_state(&state(&rig, 2)).await;
    rig.put_state(&state(&rig, 3)).await;
    rig.put_torque(&torque(&rig, 2)).await;
    rig.put_torque(&torque(&rig, 3)).await;
    rig.put_state(&state(&rig, 2)).await;
    rig.put_state(&state(&rig, 4)).await;
    rig.finished(4, 0.004).await;
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    rig.put_torque(&torque(&rig, 4)).await;

    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert!(summary.finished && summary.success, "{summary:?}");
    assert_eq!(summary.steps_written, 5);
    assert_eq!(summary.first_step, Some(0));
    assert_eq!(summary.last_step, Some(4));
    assert_eq!(summary.steps_missing, 0);

    let text = std::fs::read_to_string(&path).expect("read");
    let want = [
        r#"{"step":0,"t":0.0,"q":[0.5,0.25,1.0,0.125],"qd":[0.0,-0.0,1e-300,3.141592653589793],"tau":[0.0,0.30000000000000004,-1.5e-17,9.81]}"#,
        r#"{"step":1,"t":0.001,"q":[0.625,0.25,1.0,0.125],"qd":[0.0,-0.0,1e-300,3.141592653589793],"tau":[1.0,0.30000000000000004,-1.5e-17,9.81]}"#,
        r#"{"step":2,"t":0.002,"q":[0.75,0.25,1.0,0.125],"qd":[0.0,-0.0,1e-300,3.141592653589793],"tau":[2.0,0.30000000000000004,-1.5e-17,9.81]}"#,
        r#"{"step":3,"t":0.003,"q":[0.875,0.25,1.0,0.125],"qd":[0.0,-0.0,1e-300,3.141592653589793],"tau":[3.0,0.30000000000000004,-1.5e-17,9.81]}"#,
        r#"{"step":4,"t":0.004,"q":[1.0,0.25,1.0,0.125],"qd":[0.0,-0.0,1e-300,3.141592653589793],"tau":[4.0,0.30000000000000004,-1.5e-17,9.81]}"#,
    ];
    let got: Vec<&str> = text.lines().collect();
    assert_eq!(got, want);
    assert!(text.ends_with('\n'));
    for (k, l) in want.iter().enumerate() {
        assert_eq!(*l, expected_line(k as u64));
    }

    // Bit-exact round trip of what the publishers sent.
    let lines = wmra_bridge::parse_lines(&text).expect("parses");
    for l in &lines {
        let s = state(&rig, l.step);
        let c = torque(&rig, l.step);
        assert_eq!(l.t.to_bits(), s.t.to_bits());
        for (a, b) in
            l.q.iter()
                .chain(&l.qd)
                .chain(&l.tau)
                .zip(s.q.iter().chain(&s.qd).chain(&c.tau))
        {
            assert_eq!(a.to_bits(), b.to_bits(), "step {}", l.step);
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn late_join_and_shutdown_flush() {
    let mut rig = Rig::new("bridge-late").await;
    // Steps the bridge never hears.
    for k in 0..3 {
        rig.put_state(&state(&rig, k)).await;
        rig.put_torque(&torque(&rig, k)).await;
    }
    let tmp_path = TempFile::new("late.jsonl");
    let path = tmp_path.path();
    let cfg = rig.config(Params::default(), Some(path.clone()));
    let h = rig.start(cfg, None).await;
    // The torque of a state the bridge missed, then the run goes on.
    rig.put_torque(&torque(&rig, 3)).await;
    for k in 4..8 {
        rig.put_state(&state(&rig, k)).await;
        rig.put_torque(&torque(&rig, k)).await;
    }
    // State 8 never gets its torque before the shutdown: it is not written.
    rig.put_state(&state(&rig, 8)).await;
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    rig.shutdown();
    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert!(!summary.finished);
    assert_eq!(summary.first_step, Some(4));
    assert_eq!(summary.last_step, Some(7));
    let text = std::fs::read_to_string(&path).expect("read");
    let steps: Vec<u64> = wmra_bridge::parse_lines(&text)
        .expect("parses")
        .iter()
        .map(|l| l.step)
        .collect();
    assert_eq!(steps, vec![4, 5, 6, 7]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_finished_status_completes_a_last_step_whose_command_was_lost() {
    let mut rig = Rig::new("bridge-final").await;
    let tmp_path = TempFile::new("final.jsonl");
    let path = tmp_path.path();
    let params = Params {
        finish_timeout: 0.3,
        history_timeout: 0.2,
        ..Params::default()
    };
    let cfg = rig.config(params, Some(path.clone()));
    let h = rig.start(cfg, None).await;
    for k in 0..=3 {
        rig.put_state(&state(&rig, k)).await;
        if k < 3 {
            rig.put_torque(&torque(&rig, k)).await;
        }
    }
    // TorqueCommand 3 never reaches the bridge (the plant got it and ended the run, and the
    // plant is gone before a history query): FINISHED says what the plant accepted.
    rig.finished_with(3, 0.003, torque(&rig, 3).tau).await;
    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert!(summary.finished && summary.success, "{summary:?}");
    assert_eq!(summary.steps_written, 4, "{summary:?}");
    assert_eq!(summary.steps_missing, 0, "{summary:?}");
    assert_eq!(summary.incomplete, None, "{summary:?}");
    assert_eq!(summary.refused, 0, "{summary:?}");
    let text = std::fs::read_to_string(&path).expect("read");
    let want: Vec<String> = (0..=3).map(expected_line).collect();
    let got: Vec<&str> = text.lines().collect();
    assert_eq!(got, want);
}
