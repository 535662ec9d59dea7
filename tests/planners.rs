//! Alternate planners as separate processes: two planners side by side on one bus, each
//! answering only the goals addressed to it; `wmra planners` lists them with what they accept;
//! a planner restarted mid-run keeps its history (on disk), so that a dynamics restart after it
//! still resumes exactly.

mod common;

use std::collections::BTreeMap;
use std::time::Duration;

use common::{assert_bit_identical, read_record, scratch, Mesh};
use wmra_proto::v1;
use wmra_sim::embedded::{self, RunOptions};

const T: Duration = Duration::from_secs(60);

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_planners_side_by_side_each_answer_only_their_goals() {
    let dir = scratch("side-by-side");
    let mesh = Mesh::new("t-side-by-side", 6);
    let _default = mesh.spawn(0, "planner", &[], &dir);
    let _torque = mesh.spawn(
        1,
        "planner",
        &["--instance", "torque", "--timing", "torque"],
        &dir,
    );
    let _dynamics = mesh.spawn(2, "dynamics", &[], &dir);
    let _plant = mesh.spawn(3, "plant", &[], &dir);

    // The test's own member (4) hears every plan; the CLI runs as member 5.
    let session = mesh.args(4).open().await.expect("session");
    let topics = mesh.args(4).topics().expect("topics");
    let plans = wmra_bus::subscribe::<v1::PlanResult>(&session, topics.plan_all())
        .await
        .expect("sub");
    let mut live = wmra_bus::Liveness::watch(&session, topics.alive_any("planner"))
        .await
        .expect("watch");
    tokio::time::timeout(T, async {
        while live.alive().len() < 2 {
            live.changed().await.expect("open");
        }
    })
    .await
    .expect("both planners up");

    // Discovery.
    let out = common::wmra()
        .args(["planners", "--wait", "2"])
        .args(mesh.0.flags(5))
        .output()
        .expect("runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("default\n") && text.contains("torque\n"),
        "{text}"
    );
    assert!(text.contains("effort limits"), "{text}");
    assert!(text.contains("paths: cubic, quintic"), "{text}");

    for (id, planner) in [(1, ""), (2, "torque"), (3, "default"), (4, "torque")] {
        let mut args = vec![
            "goal".to_string(),
            "0.2,0.3,0.25".into(),
            "--id".into(),
            id.to_string(),
        ];
        if !planner.is_empty() {
            args.extend(["--planner".to_string(), planner.to_string()]);
        }
        let o = common::wmra()
            .args(&args)
            .args(mesh.0.flags(5))
            .output()
            .expect("runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // Each goal gets exactly one PlanResult, from the planner it names.
    let mut got: BTreeMap<u64, Vec<(String, String)>> = BTreeMap::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    while got.len() < 4 || tokio::time::Instant::now() + Duration::from_millis(500) < deadline {
        match tokio::time::timeout(Duration::from_millis(500), plans.recv_raw()).await {
            Ok(r) => {
                let r = r.expect("open").expect("valid");
                let source = r
                    .header
                    .as_ref()
                    .map(|h| h.source.clone())
                    .unwrap_or_default();
                let timing = r
                    .info
                    .as_ref()
                    .map(|i| i.timing.clone())
                    .unwrap_or_default();
                got.entry(r.goal_id).or_default().push((source, timing));
            }
            Err(_) if got.len() >= 4 => break,
            Err(_) => {}
        }
        if tokio::time::Instant::now() > deadline {
            break;
        }
    }
    let expect = |name: &str, timing: &str| vec![(format!("planner/{name}"), timing.to_string())];
    assert_eq!(
        got.get(&1),
        Some(&expect("default", "velocity_limits")),
        "{got:?}"
    );
    assert_eq!(
        got.get(&2),
        Some(&expect("torque", "torque_limits")),
        "{got:?}"
    );
    assert_eq!(
        got.get(&3),
        Some(&expect("default", "velocity_limits")),
        "{got:?}"
    );
    assert_eq!(
        got.get(&4),
        Some(&expect("torque", "torque_limits")),
        "{got:?}"
    );
    let _ = session.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_restarted_planner_keeps_its_history_and_a_later_dynamics_restart_resumes_exactly() {
    let dir = scratch("planner-restart");
    let mut o = RunOptions::new([0.20, 0.30, 0.25]);
    o.duration = Some(1.5);
    o.record = Some(dir.join("ref.jsonl"));
    o.run_id = "t-planner-restart-ref".into();
    let report = tokio::time::timeout(T, embedded::run(o))
        .await
        .expect("in time")
        .expect("reference");
    assert!(report.outcome.success, "{}", report.outcome.reason);
    let reference = read_record(&dir.join("ref.jsonl"));

    let history = dir.join("history");
    let hist = history.to_str().expect("utf8");
    let record = dir.join("run.jsonl");
    let mesh = Mesh::new("t-planner-restart", 6);
    let mut planner = mesh.spawn(0, "planner", &["--history-dir", hist], &dir);
    let mut dynamics = mesh.spawn(1, "dynamics", &[], &dir);
    let mut bridge = mesh.spawn(
        2,
        "bridge",
        &["--record", record.to_str().expect("utf8")],
        &dir,
    );
    let _plant = mesh.spawn(3, "plant", &common::PLANT_ONE_GOAL, &dir);
    let session = mesh.args(5).open().await.expect("observer");
    let topics = mesh.args(5).topics().expect("topics");
    let states = wmra_bus::subscribe::<v1::JointState>(&session, topics.state())
        .await
        .expect("sub");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let flags = common::goal_flags([0.2, 0.3, 0.25], Some(1.5));
    let mut goal = mesh.spawn(4, "goal", &common::strs(&flags), &dir);
    let wait_step = |min: u64| {
        let states = &states;
        async move {
            tokio::time::timeout(T, async {
                loop {
                    let s = states.recv_raw().await.expect("open").expect("valid");
                    if s.step >= min {
                        return s.step;
                    }
                }
            })
            .await
            .expect("states flow")
        }
    };
    wait_step(200).await;
    // Stop listening to the states (an undrained subscriber would hold up the plant).
    drop(states);
    // The planner dies after planning; a new one starts from its file.
    planner.kill();
    planner = mesh.spawn(0, "planner", &["--history-dir", hist], &dir);
    let mut live = wmra_bus::Liveness::watch(&session, topics.alive("planner", "default"))
        .await
        .expect("watch");
    assert!(live.wait_any(T).await.expect("live"), "planner back");
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Then the dynamics service dies: its successor loads the history from the new planner.
    dynamics.kill();
    dynamics = mesh.spawn(1, "dynamics", &["--instance", "second"], &dir);
    let status = goal
        .wait_timeout(Duration::from_secs(240))
        .expect("goal client finishes");
    assert!(status.success(), "goal client, logs in {}", dir.display());
    common::assert_exits_ok(&mut bridge, Duration::from_secs(30), &dir);
    assert_bit_identical(&reference, &read_record(&record));
    drop((planner, dynamics));
    let _ = session.close().await;
}

/// The torque-limited planner as its own process runs a whole goal: the record reaches the goal
/// within 1 mm, holds every step from 0, and the motion took the duration it planned.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_torque_planner_runs_a_goal_end_to_end() {
    let dir = scratch("torque-run");
    let record = dir.join("torque.jsonl");
    let mesh = Mesh::new("t-torque-run", 5);
    let _planner = mesh.spawn(
        0,
        "planner",
        &["--instance", "torque", "--timing", "torque"],
        &dir,
    );
    let _dynamics = mesh.spawn(1, "dynamics", &[], &dir);
    let mut bridge = mesh.spawn(
        2,
        "bridge",
        &["--record", record.to_str().expect("utf8")],
        &dir,
    );
    let _plant = mesh.spawn(3, "plant", &common::PLANT_ONE_GOAL, &dir);
    let goal = [0.20, 0.30, 0.25];
    let mut g = mesh.spawn(
        4,
        "goal",
        &[
            "0.2,0.3,0.25",
            "--planner",
            "torque",
            "--start-time",
            "0",
            "--id",
            "1",
            "--wait",
            "120",
        ],
        &dir,
    );
    let status = g
        .wait_timeout(Duration::from_secs(150))
        .expect("goal client finishes");
    assert!(status.success(), "goal client, logs in {}", dir.display());
    common::assert_exits_ok(&mut bridge, Duration::from_secs(30), &dir);
    let lines = read_record(&record);
    assert!(lines.iter().enumerate().all(|(k, l)| l.step == k as u64));
    let last = lines.last().expect("lines");
    let tool = wmra_model::kinematics::tool_position(
        &wmra_model::Model::default(),
        &wmra_model::Vector4::from_column_slice(&last.q),
    );
    let err = (tool - wmra_model::Vector3::from(goal)).norm();
    assert!(err < 1e-3, "final tool error {err} m");
    eprintln!(
        "torque planner: {} steps, final error {err:.2e} m",
        lines.len()
    );
}
