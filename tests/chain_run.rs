//! The paper's future work co-simulated: the track round the chair (4 DOF, curved)
//! and the vertical rail (5 DOF) run through all four services, in one process over Zenoh
//! (`wmra run`), fused, and as separate processes, each taking the model from its file; the
//! records are byte-identical across the three and the goals are reached within 1 mm. Two
//! services started with different models refuse each other's messages, naming the DOF, and the
//! run ends in a bounded error instead of hanging.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::{read_record, scratch, Mesh};
use wmra_model::chain::{Chain, S};
use wmra_model::Vector3;
use wmra_sim::embedded::{self, RunOptions};

fn model_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("examples/models")
        .join(name)
}

fn options(
    model: &str,
    goal: [f64; 3],
    duration: Option<f64>,
    record: &Path,
    run: &str,
) -> RunOptions {
    let mut o = RunOptions::new(goal);
    o.model = Chain::from_file(&model_file(model)).expect("the example model");
    o.duration = duration;
    o.record = Some(record.to_path_buf());
    o.run_id = run.to_string();
    o.timeout = Duration::from_secs(240);
    o
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The four services as processes, each with `--model FILE`, the goal from `wmra goal`.
fn processes(
    run: &str,
    model: &Path,
    goal: [f64; 3],
    extra_goal: &[&str],
    dir: &Path,
    record: &Path,
) {
    let m = model.to_str().expect("utf8");
    let mesh = Mesh::new(run, 5);
    let _planner = mesh.spawn(0, "planner", &["--model", m], dir);
    let _dynamics = mesh.spawn(1, "dynamics", &["--model", m], dir);
    let mut bridge = mesh.spawn(
        2,
        "bridge",
        &["--model", m, "--record", record.to_str().expect("utf8")],
        dir,
    );
    let mut plant_args: Vec<&str> = common::PLANT_ONE_GOAL.to_vec();
    plant_args.extend_from_slice(&["--model", m]);
    let _plant = mesh.spawn(3, "plant", &plant_args, dir);
    let g = format!("{},{},{}", goal[0], goal[1], goal[2]);
    // Flags first: the goal's x is negative, so it follows `--`.
    let mut args = vec!["--start-time", "0", "--id", "1", "--wait", "240"];
    args.extend_from_slice(extra_goal);
    args.extend_from_slice(&["--", g.as_str()]);
    let mut gp = mesh.spawn(4, "goal", &args, dir);
    let _ = gp.wait_timeout(Duration::from_secs(240));
    common::assert_exits_ok(&mut bridge, Duration::from_secs(60), dir);
}

/// The run of `goal` on `model` fused, embedded and as processes: it reaches the goal within
/// 1 mm and the three records are byte-identical. Returns the embedded run's record.
async fn three_ways(name: &str, model: &str, goal: [f64; 3], duration: Option<f64>) -> PathBuf {
    let dir = scratch(&format!("chain-{name}"));
    let rec = |how: &str| dir.join(format!("{name}-{how}.jsonl"));
    let (fused, bus, procs) = (rec("fused"), rec("bus"), rec("procs"));
    let run = |how: &str| format!("t-{name}-{how}");
    let f = wmra_sim::fused::run(&options(model, goal, duration, &fused, &run("f")))
        .expect("fused run");
    assert!(f.outcome.success, "{}", f.outcome.reason);
    let e = tokio::time::timeout(
        Duration::from_secs(240),
        embedded::run(options(model, goal, duration, &bus, &run("e"))),
    )
    .await
    .expect("in time")
    .expect("embedded run");
    assert!(e.outcome.success, "{}", e.outcome.reason);
    assert!(e.tool_error < 1e-3, "tool error {} m", e.tool_error);
    assert_eq!(f.outcome.reason, e.outcome.reason);
    assert!(
        bytes(&fused) == bytes(&bus),
        "fused and embedded records differ"
    );
    let d = duration.map(|d| d.to_string());
    let extra: Vec<&str> = match &d {
        Some(d) => vec!["--duration", d.as_str()],
        None => Vec::new(),
    };
    processes(&run("p"), &model_file(model), goal, &extra, &dir, &procs);
    assert!(
        bytes(&fused) == bytes(&procs),
        "fused and multi-process records differ (logs in {})",
        dir.display()
    );
    bus
}

/// Round the front-right corner: from the right armrest's rear end (s = 0) to a goal in front
/// of the seat, left of its centre line; the carriage rides the armrest and the whole corner
/// arc (s in [0.54, 0.54 + 0.05 pi]) onto the front bar.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_run_round_the_front_corner_reaches_its_goal_within_a_millimetre() {
    let goal = [-0.45, 0.80, 0.15];
    let bus = three_ways("corner", "around-chair.toml", goal, Some(3.0)).await;
    let chain = Chain::from_file(&model_file("around-chair.toml")).expect("model");
    let lines = read_record(&bus);
    assert!(
        lines.iter().all(|l| l.dof() == 4),
        "4 entries per joint vector"
    );
    let arc = (0.54, 0.54 + 0.05 * std::f64::consts::PI);
    let s: Vec<f64> = lines.iter().map(|l| l.q[S]).collect();
    assert!(s[0] == 0.0, "starts at the armrest's rear end");
    assert!(
        s.iter().any(|x| (arc.0..arc.1).contains(x)),
        "rides the corner arc"
    );
    let last = lines.last().expect("lines");
    assert!(
        last.q[S] > arc.1,
        "ends on the front bar: s = {}",
        last.q[S]
    );
    let tool = chain.tool_position(&last.q.to_vector5());
    let err = (tool - Vector3::from(goal)).norm();
    assert!(
        err < 1e-3,
        "the record's last tool position is {err} m from the goal"
    );
    // The carriage turned with the track: at the end its tangent points along -x (the front bar).
    let t = chain.track_point(last.q[S]);
    assert!(t.tangent().x < -0.999, "tangent {:?}", t.tangent());
}

/// The rail lifts the base to bring the tool to the user's mouth: 5 DOF through all services.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_rail_brings_the_tool_to_the_mouth() {
    let bus = three_ways("mouth", "around-chair-rail.toml", [-0.25, 0.15, 0.45], None).await;
    let lines = read_record(&bus);
    assert!(
        lines.iter().all(|l| l.dof() == 5),
        "5 entries per joint vector"
    );
    let (first, last) = (&lines[0], lines.last().expect("lines"));
    assert!(
        last.q[4] - first.q[4] > 0.1,
        "the rail lifted the base: z_b {} -> {}",
        first.q[4],
        last.q[4]
    );
}

/// A plant with the rail and a dynamics service without it: the dynamics service refuses the
/// 5-entry states naming the DOF, and the plant gives up within its bound instead of waiting for
/// ever.
#[test]
fn services_with_different_models_refuse_each_other_and_end() {
    let dir = scratch("chain-mismatch");
    let rail = model_file("around-chair-rail.toml");
    let m = rail.to_str().expect("utf8");
    let mesh = Mesh::new("t-mismatch", 5);
    let _planner = mesh.spawn(0, "planner", &["--model", m], &dir);
    let mut dynamics = mesh.spawn(1, "dynamics", &[], &dir);
    let _bridge = mesh.spawn(2, "bridge", &["--model", m], &dir);
    let params = dir.join("plant.toml");
    std::fs::write(&params, "step_timeout = 5.0\n").expect("params");
    let p = params.to_str().expect("utf8");
    let mut plant_args: Vec<&str> = common::PLANT_ONE_GOAL.to_vec();
    plant_args.extend_from_slice(&["--model", m, "--params", p]);
    let mut plant = mesh.spawn(3, "plant", &plant_args, &dir);
    let mut gp = mesh.spawn(
        4,
        "goal",
        &[
            "--start-time",
            "0",
            "--id",
            "1",
            "--wait",
            "20",
            "--",
            "-0.25,0.15,0.45",
        ],
        &dir,
    );
    let status = plant.wait_timeout(Duration::from_secs(90));
    let _ = gp.wait_timeout(Duration::from_secs(30));
    dynamics.kill();
    let status = status.expect("the plant ends within its bound");
    assert!(!status.success(), "the plant must fail, not succeed");
    let logs: String = std::fs::read_dir(&dir)
        .expect("logs")
        .filter_map(|e| std::fs::read_to_string(e.ok()?.path()).ok())
        .collect();
    assert!(
        logs.contains("has 5 entries, expected 4"),
        "the refusal names the DOF (logs in {})",
        dir.display()
    );
    assert!(
        logs.contains("within step_timeout = 5 s"),
        "the plant names what it waited for (logs in {})",
        dir.display()
    );
}
