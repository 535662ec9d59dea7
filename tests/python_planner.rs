//! A planner written in Python (`python/`, `examples/python/straight_line.py`) against the Rust
//! services as separate processes over loopback Zenoh: the tool follows the straight line from
//! the home pose to the goal (checked on the record with the Rust FK), and the package's own
//! tests (regenerated messages, IK against `wmra model`, the helper over Zenoh) pass.
//!
//! Needs `python3` with the package's dependencies (`pip install ./python`) and grpcio-tools
//! (`pip install -r tools/requirements.txt`). The processes import the package from the work
//! tree (`PYTHONPATH=python`), so they test this checkout. Without the packages the tests fail
//! with the install hint; `WMRA_SKIP_PYTHON_CHECKS=1` skips them instead, saying so loudly (the
//! policy of `crates/model/tests/common/python.rs`).

mod common;
#[path = "../crates/model/tests/common/python.rs"]
mod python;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{read_record, scratch, Mesh, Proc};
use wmra_model::{kinematics, Model, Vector3, Vector4};
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

/// Reached from the home pose `[pi/2, pi/4, pi/2, 0]` along a straight line with the track at
/// 0 and every joint within its limits (the arm starts on its flipped-shoulder branch, so the
/// line stays at Y < 0; `python/tests/test_straight_line.py` holds the same goal).
const GOAL: [f64; 3] = [0.10, -0.05, 0.25];
const INSTALL_HINT: &str = "pip install ./python";
/// How long the Python planner may take to show its liveliness token.
const PLANNER_START: Duration = Duration::from_secs(30);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `python3` importing the `wmra` package of this work tree.
fn python() -> Command {
    let mut c = Command::new("python3");
    c.env("PYTHONPATH", repo().join("python"))
        .current_dir(repo());
    c
}

/// Whether `check` runs: true when python3 imports the package and its dependencies (the
/// shared policy of the Python checks).
fn require_python(check: &str) -> bool {
    python::require_imports(
        python(),
        "zenoh, google.protobuf, numpy, wmra.planner",
        check,
        INSTALL_HINT,
    )
}

#[test]
fn the_python_package_tests_pass() {
    if !require_python("the Python package's unit tests (python/tests)") {
        return;
    }
    let out = python()
        .args(["-m", "unittest", "discover", "-s", "python/tests"])
        .env("WMRA_BIN", env!("CARGO_BIN_EXE_wmra"))
        .stdin(Stdio::null())
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&out.stderr);
    let _ = writeln!(std::io::stderr().lock(), "{text}");
    assert!(out.status.success(), "python/tests failed:\n{text}");
}

/// Wall-clock arrivals seen by the test's own session.
#[derive(Debug, Default)]
struct Stamps {
    goal: Option<Instant>,
    admission: Option<Instant>,
    plan: Option<(Instant, v1::PlanResult)>,
    first_torque: Option<Instant>,
}

/// Subscribe to the goal, the line planner's admissions, the plans and the torques, stamping
/// the first of each (the torque: the first that tracks goal 1).
async fn watch(
    session: &zenoh::Session,
    topics: &Topics,
) -> (Arc<Mutex<Stamps>>, Vec<zenoh::pubsub::Subscriber<()>>) {
    let stamps = Arc::new(Mutex::new(Stamps::default()));
    let mut subs = Vec::new();
    for (i, key) in [
        topics.goal(),
        topics.admission("line"),
        topics.plan("line"),
        topics.torque(),
    ]
    .into_iter()
    .enumerate()
    {
        let st = stamps.clone();
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |s| {
                let now = Instant::now();
                let bytes = s.payload().to_bytes();
                let mut st = st.lock().expect("stamps");
                match i {
                    0 => {
                        st.goal.get_or_insert(now);
                    }
                    1 => {
                        st.admission.get_or_insert(now);
                    }
                    2 => {
                        if st.plan.is_none() {
                            if let Ok(r) = wmra_proto::decode::<v1::PlanResult>(&bytes) {
                                st.plan = Some((now, r));
                            }
                        }
                    }
                    _ => {
                        let tracks = wmra_proto::decode::<v1::TorqueCommand>(&bytes)
                            .is_ok_and(|c| c.goal_id == 1);
                        if tracks {
                            st.first_torque.get_or_insert(now);
                        }
                    }
                }
            })
            .await
            .unwrap_or_else(|e| panic!("subscribe {key}: {e}"));
        subs.push(sub);
    }
    (stamps, subs)
}

fn spawn_python_planner(mesh: &Mesh, i: usize, log: &Path) -> Proc {
    let f = std::fs::File::create(log).expect("log file");
    let child = python()
        .arg("-u")
        .arg(repo().join("examples/python/straight_line.py"))
        .args(mesh.0.flags(i))
        .stdin(Stdio::null())
        .stdout(f.try_clone().expect("log file"))
        .stderr(f)
        .spawn()
        .expect("python3 starts");
    Proc {
        name: "python3 examples/python/straight_line.py".into(),
        child,
    }
}

/// Distance of `p` from the line through `a` and `b`.
fn from_line(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let d = (b - a).normalize();
    let v = p - a;
    (v - d * v.dot(&d)).norm()
}

fn ms(a: Instant, b: Instant) -> f64 {
    b.saturating_duration_since(a).as_secs_f64() * 1e3
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_python_line_planner_moves_the_tool_along_a_straight_line() {
    if !require_python("the Python line planner against the Rust services") {
        return;
    }
    let dir = scratch("python-line");
    let record = dir.join("line.jsonl");
    let rec = record.to_str().expect("utf8 path");
    // Members: 0 dynamics, 1 bridge, 2 plant, 3 the Python planner, 4 `wmra goal`, 5 this test.
    let mesh = Mesh::new("t-pyline", 6);
    let topics = Topics::new(&mesh.0.run).expect("run id");
    let mut services = [
        mesh.spawn(0, "dynamics", &[], &dir),
        mesh.spawn(1, "bridge", &["--record", rec], &dir),
        mesh.spawn(2, "plant", &common::PLANT_ONE_GOAL, &dir),
    ];
    let py_log = dir.join("line-3.log");
    let mut planner = spawn_python_planner(&mesh, 3, &py_log);

    let session = tokio::time::timeout(Duration::from_secs(30), mesh.args(5).open())
        .await
        .expect("the test's session opens within 30 s")
        .expect("session");
    let (stamps, _subs) = watch(&session, &topics).await;
    let token = topics.alive(service::PLANNER, "line");
    let mut live = wmra_bus::Liveness::watch(&session, topics.alive_any(service::PLANNER))
        .await
        .expect("liveliness watch");
    assert!(
        live.wait_key(&token, PLANNER_START).await.expect("watch"),
        "no token {token} within {PLANNER_START:?}: see {}",
        py_log.display()
    );

    let target = format!("{},{},{}", GOAL[0], GOAL[1], GOAL[2]);
    let args = [
        target.as_str(),
        "--planner",
        "line",
        "--start-time",
        "0",
        "--id",
        "1",
        "--wait",
        "120",
    ];
    let mut goal = mesh.spawn(4, "goal", &args, &dir);
    let (mut goal, status) = tokio::task::spawn_blocking(move || {
        let s = goal.wait_timeout(Duration::from_secs(150));
        (goal, s)
    })
    .await
    .expect("join");
    assert!(
        status.is_some_and(|s| s.success()),
        "`wmra goal` failed or timed out: logs in {}",
        dir.display()
    );
    let _ = goal.stop(Duration::from_secs(5)).await;
    // The bridge and the plant end by themselves once the FINISHED step is written.
    for p in &mut services[1..] {
        common::assert_exits_ok(p, Duration::from_secs(30), &dir);
    }
    // SIGTERM ends the Python planner cleanly (exit status 0).
    let pid = planner.child.id().to_string();
    let killed = Command::new("kill").args(["-TERM", &pid]).status();
    assert!(killed.is_ok_and(|s| s.success()), "kill -TERM {pid}");
    let s = planner.wait_timeout(Duration::from_secs(10));
    assert!(
        s.is_some_and(|s| s.success()),
        "the Python planner did not exit 0 within 10 s of SIGTERM: {}",
        py_log.display()
    );
    let _ = services[0].stop(Duration::from_secs(10)).await;

    // The PlanResult keeps the contract: the Admission's goal, step and epoch, our name.
    let st = stamps.lock().expect("stamps");
    let (plan_at, plan) = st.plan.clone().expect("a PlanResult was seen");
    let h = plan.header.clone().expect("header");
    assert_eq!((plan.goal_id, plan.step), (1, 0));
    assert_eq!((h.schema, h.source.as_str()), (2, "planner/line"));
    assert_ne!(h.epoch, 0, "the Admission's epoch is copied");
    assert!(
        matches!(plan.outcome, Some(v1::plan_result::Outcome::Trajectory(_))),
        "{:?}",
        plan.outcome
    );

    // The record: every tool position on the line from the start to the goal.
    let lines = read_record(&record);
    let model = Model::default();
    let tool =
        |q: wmra_bridge::Joints| kinematics::tool_position(&model, &Vector4::from_column_slice(&q));
    let start = tool(lines[0].q);
    let goal_p = Vector3::from(GOAL);
    let off_line = lines
        .iter()
        .map(|l| from_line(&tool(l.q), &start, &goal_p))
        .fold(0.0, f64::max);
    let last = lines.last().expect("record has lines");
    let final_error = (tool(last.q) - goal_p).norm();
    let track = lines.iter().map(|l| l.q[3].abs()).fold(0.0, f64::max);
    let (g, a, t) = (
        st.goal.expect("goal seen"),
        st.admission.expect("admission seen"),
        st.first_torque.expect("a torque tracking goal 1"),
    );
    let _ = writeln!(
        std::io::stderr().lock(),
        "python line planner: {} steps; max distance from the line {:.3e} m (bound 2e-3), \
         final error {:.3e} m (bound 1e-3), max |y_b| {track:.3e} m; goal -> admission {:.1} ms, \
         admission -> PlanResult {:.1} ms, PlanResult -> first torque of goal 1 {:.1} ms, \
         goal -> first torque {:.1} ms",
        lines.len(),
        off_line,
        final_error,
        ms(g, a),
        ms(a, plan_at),
        ms(plan_at, t),
        ms(g, t),
    );
    assert!(final_error < 1e-3, "final tool error {final_error} m");
    assert!(off_line < 2e-3, "the tool left the line by {off_line} m");
    assert!(track < 1e-4, "the track moved by {track} m");
}
