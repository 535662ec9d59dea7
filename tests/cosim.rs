//! The co-simulation end to end: in one process (`wmra run`'s embedded default) and as separate
//! OS processes, with the lockstep guarantees of ARCHITECTURE.md.

mod common;

use std::time::Duration;

use common::{assert_bit_identical, read_record, scratch, Mesh};
use wmra_model::chain::integrator::ChainState;
use wmra_model::chain::Chain;
use wmra_model::{kinematics, Model, Vector3, Vector4};
use wmra_proto::v1;
use wmra_sim::embedded::{self, RunOptions};

const GOAL: [f64; 3] = [0.20, 0.30, 0.25];
const DURATION: f64 = 1.5;

fn options(run: &str, record: std::path::PathBuf) -> RunOptions {
    let mut o = RunOptions::new(GOAL);
    o.duration = Some(DURATION);
    o.record = Some(record);
    o.run_id = run.to_string();
    o.timeout = Duration::from_secs(240);
    o
}

async fn in_process(run: &str, record: std::path::PathBuf) -> embedded::RunReport {
    tokio::time::timeout(
        Duration::from_secs(300),
        embedded::run(options(run, record)),
    )
    .await
    .expect("run finishes in time")
    .expect("run succeeds")
}

/// A scratch folder for `name` and the in-process record every other run is held against.
async fn reference(name: &str) -> (std::path::PathBuf, Vec<wmra_bridge::Line>) {
    let dir = scratch(name);
    let path = dir.join("inproc.jsonl");
    let report = in_process(&format!("t-{name}-ref"), path.clone()).await;
    assert!(report.outcome.success, "{}", report.outcome.reason);
    (dir, read_record(&path))
}

/// `p` exits by itself, with status 0, within 30 s.
fn assert_exits_ok(p: &mut common::Proc, dir: &std::path::Path) {
    common::assert_exits_ok(p, Duration::from_secs(30), dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn in_process_run_reaches_the_goal_and_every_step_is_one_rk4_step() {
    let dir = scratch("inproc");
    let record = dir.join("run.jsonl");
    let report = in_process("t-inproc", record.clone()).await;
    assert!(report.outcome.success, "{}", report.outcome.reason);
    assert!(
        report.tool_error < 1e-3,
        "tool error {} m",
        report.tool_error
    );

    let lines = read_record(&record);
    let params = wmra_plant::Params::default();
    let model = Model::default();
    let chain = Chain::straight(model.clone());
    assert_eq!(
        lines.len() as u64,
        report.outcome.last_step + 1,
        "one line per step"
    );
    assert_eq!(report.recorded_steps, lines.len() as u64);
    let last = lines.last().expect("lines");
    assert!(last.t >= DURATION, "ends after the path: t = {}", last.t);
    assert!(
        last.qd.iter().all(|v| v.abs() <= params.rest_velocity),
        "at rest: {:?}",
        last.qd
    );
    let tool = kinematics::tool_position(&model, &Vector4::from_column_slice(&last.q));
    assert!((tool - Vector3::from(GOAL)).norm() < 1e-3, "tool {tool:?}");

    // Each recorded step is exactly one plant step (RK4) of the model under the recorded torque.
    for (k, w) in lines.windows(2).enumerate() {
        assert_eq!(w[0].step, k as u64, "steps are contiguous");
        assert_eq!(w[0].t.to_bits(), (k as f64 * params.dt).to_bits());
        let s = ChainState {
            q: w[0].q.to_vector5(),
            qd: w[0].qd.to_vector5(),
        };
        let next =
            wmra_plant::step_once(&chain, &params, &s, &w[0].tau.to_vector5()).expect("step");
        assert_eq!(next.q, w[1].q.to_vector5(), "q at step {}", k + 1);
        assert_eq!(next.qd, w[1].qd.to_vector5(), "qd at step {}", k + 1);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_unreachable_goal_fails_with_the_planners_reason() {
    let mut o = RunOptions::new([1.0, 0.2, 0.2]);
    o.run_id = "t-unreach".into();
    o.timeout = Duration::from_secs(120);
    let report = tokio::time::timeout(Duration::from_secs(180), embedded::run(o))
        .await
        .expect("in time")
        .expect("the run itself works");
    assert!(!report.outcome.success);
    assert!(
        report.outcome.reason.contains("rejected") && report.outcome.reason.contains("reach"),
        "{}",
        report.outcome.reason
    );
    assert!(report.rejection.is_some());

    // And the CLI exits non-zero with the reason.
    let out = common::wmra()
        .args(["run", "--goal", "1.0,0.2,0.2", "--run", "t-unreach-cli"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("reach"), "{err}");
}

#[test]
fn the_cli_refuses_bad_goals_naming_the_flag() {
    for (args, needle) in [
        (vec!["run", "--goal", "0.2,0.3"], "X,Y,Z"),
        (vec!["run", "--goal", "0.2,0.3,nan"], "finite"),
        (
            vec!["run", "--goal", "0.2,0.3,0.2", "--duration=-1"],
            "--duration",
        ),
        (vec!["run", "--goal", "0.2,0.3,0.2", "--dt", "5"], "dt"),
        (
            vec!["run", "--goal", "0.2,0.3,0.2", "--track-policy", "fixed"],
            "--track",
        ),
    ] {
        let out = common::wmra().args(&args).output().expect("runs");
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// Start planner, dynamics, bridge and plant as four processes (members 0..4 of `mesh`).
fn start_services(
    mesh: &Mesh,
    dir: &std::path::Path,
    record: &std::path::Path,
) -> Vec<common::Proc> {
    let rec = record.to_str().expect("utf8 path");
    vec![
        mesh.spawn(0, "planner", &[], dir),
        mesh.spawn(1, "dynamics", &[], dir),
        mesh.spawn(2, "bridge", &["--record", rec], dir),
        mesh.spawn(3, "plant", &common::PLANT_ONE_GOAL, dir),
    ]
}

fn send_goal(mesh: &Mesh, dir: &std::path::Path) -> common::Proc {
    let flags = common::goal_flags(GOAL, Some(DURATION));
    mesh.spawn(4, "goal", &common::strs(&flags), dir)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn separate_processes_give_a_bit_identical_record() {
    processes_match_the_reference("procs", Mesh::new("t-procs", 5)).await;
}

/// Planner, dynamics, bridge, plant and a goal client as processes of `mesh`: the record is
/// bit-identical to the in-process run's.
async fn processes_match_the_reference(name: &str, mesh: Mesh) {
    let (dir, reference) = reference(name).await;
    let record = dir.join(format!("{name}.jsonl"));
    let mut services = start_services(&mesh, &dir, &record);
    let mut goal = send_goal(&mesh, &dir);
    let status = goal
        .wait_timeout(Duration::from_secs(240))
        .expect("goal client finishes");
    assert!(status.success(), "goal client: see {}", dir.display());
    // The bridge and the plant exit by themselves once the FINISHED step is written.
    assert_exits_ok(&mut services[2], &dir);
    assert_exits_ok(&mut services[3], &dir);
    assert_bit_identical(&reference, &read_record(&record));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_same_host_setting_over_unix_sockets_gives_a_bit_identical_record() {
    let mut mesh = Mesh::new("t-same-host", 5);
    mesh.0.link = wmra_harness::procs::Link::Unix;
    mesh.0.config =
        Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/same-host.json5"));
    processes_match_the_reference("same-host", mesh).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn killing_dynamics_pauses_sim_time_and_a_restart_resumes_exactly() {
    let (dir, reference) = reference("kill").await;

    let record = dir.join("killed.jsonl");
    let mesh = Mesh::new("t-kill", 6);
    let mut services = start_services(&mesh, &dir, &record);

    // An observer on the bus: the clock phases and the steps published.
    let session = mesh.args(5).open().await.expect("observer session");
    let topics = mesh.args(5).topics().expect("topics");
    let clock = wmra_bus::subscribe::<v1::ClockStatus>(&session, topics.clock())
        .await
        .expect("sub");
    let states = wmra_bus::subscribe::<v1::JointState>(&session, topics.state())
        .await
        .expect("sub");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut goal = send_goal(&mesh, &dir);

    // Let it run a little, then kill the dynamics service outright.
    let mut last_step = 0u64;
    while last_step < 300 {
        let s = tokio::time::timeout(Duration::from_secs(60), states.recv_raw())
            .await
            .expect("states flow")
            .expect("open")
            .expect("valid");
        last_step = last_step.max(s.step);
    }
    services[1].kill();

    // The plant pauses sim time and says so.
    let paused = tokio::time::timeout(Duration::from_secs(30), async {
        loop {
            let c = clock.recv_raw().await.expect("open").expect("valid");
            if c.phase == v1::ClockPhase::Paused as i32 {
                return c;
            }
        }
    })
    .await
    .expect("PAUSED within 30 s");
    assert!(paused.step >= 300, "{paused:?}");
    // Drain, then check that sim time stands still while dynamics is gone.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut max_seen = 0;
    while let Some(Ok(s)) = states.try_recv_raw() {
        max_seen = max_seen.max(s.step);
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    while let Some(Ok(s)) = states.try_recv_raw() {
        assert!(
            s.step <= max_seen.max(paused.step),
            "sim time moved while paused: {}",
            s.step
        );
    }

    // Restart: the run resumes and finishes with no lost or doubled step.
    services.push(mesh.spawn(1, "dynamics", &["--instance", "restarted"], &dir));
    let status = goal
        .wait_timeout(Duration::from_secs(240))
        .expect("goal client finishes");
    assert!(status.success(), "goal client, logs in {}", dir.display());
    assert_exits_ok(&mut services[2], &dir);
    let lines = read_record(&record);
    for (k, l) in lines.iter().enumerate() {
        assert_eq!(l.step, k as u64, "no lost or doubled step");
    }
    assert_bit_identical(&reference, &lines);
    let _ = session.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_router_with_clients_from_deploy_gives_the_same_record() {
    let (dir, reference) = reference("router").await;

    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let router_cfg = root.join("deploy/router.json5");
    let client_cfg = root.join("deploy/client.json5");
    let port = wmra_bus::free_local_ports(1).expect("port")[0];
    let ep = wmra_bus::tcp_local(port);
    let record = dir.join("router.jsonl");
    let run = ["--run", "t-router"];
    let spawn = |name: &str, args: Vec<String>| {
        let log = std::fs::File::create(dir.join(format!("{name}.log"))).expect("log");
        let child = common::wmra()
            .arg(name)
            .args(args)
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("spawn");
        common::Proc {
            name: name.to_string(),
            child,
        }
    };
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let router = router_cfg.to_str().expect("utf8");
    let client = client_cfg.to_str().expect("utf8");
    // The plant is the router; everyone else is its client. The clients start first: they
    // must wait for their router rather than give up.
    let mut procs = Vec::new();
    for (name, extra) in [
        ("planner", vec![]),
        ("dynamics", vec![]),
        ("bridge", vec!["--record", record.to_str().expect("utf8")]),
    ] {
        procs.push(spawn(
            name,
            s(&[&run[..], &["--config", client, "-e", &ep], &extra[..]].concat()),
        ));
    }
    std::thread::sleep(Duration::from_millis(500));
    procs.push(spawn(
        "plant",
        s(&[
            &run[..],
            &[
                "--config",
                router,
                "-l",
                &ep,
                "--start",
                "on-goal",
                "--stop-at-rest",
                "--wait-for",
                "bridge",
            ],
        ]
        .concat()),
    ));
    let goal = format!("{},{},{}", GOAL[0], GOAL[1], GOAL[2]);
    let dur = DURATION.to_string();
    let mut g = spawn(
        "goal",
        s(&[
            &[goal.as_str()][..],
            &run[..],
            &[
                "--config",
                client,
                "-e",
                &ep,
                "--duration",
                &dur,
                "--start-time",
                "0",
                "--id",
                "1",
                "--wait",
                "240",
            ],
        ]
        .concat()),
    );
    // The goal client waits for the plant; the plant waits for a dynamics service.
    let status = g
        .wait_timeout(Duration::from_secs(240))
        .expect("goal client finishes");
    assert!(status.success(), "logs in {}", dir.display());
    assert_exits_ok(&mut procs[2], &dir);
    assert_exits_ok(&mut procs[3], &dir);
    assert_bit_identical(&reference, &read_record(&record));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn realtime_mode_paces_sim_time_to_the_wall_clock() {
    let dir = scratch("realtime");
    let mut o = options("t-realtime", dir.join("rt.jsonl"));
    o.duration = Some(0.5);
    o.plant.mode = wmra_plant::ClockModeParam::Realtime;
    let report = tokio::time::timeout(Duration::from_secs(120), embedded::run(o))
        .await
        .expect("in time")
        .expect("runs");
    assert!(report.outcome.success, "{}", report.outcome.reason);
    assert!(report.tool_error < 1e-3, "{}", report.tool_error);
    // Paced: the wall time is at least the sim time (less the first step).
    assert!(
        report.wall_seconds >= report.outcome.t - 0.01,
        "wall {} s for {} s of sim time",
        report.wall_seconds,
        report.outcome.t
    );
    // The run says how well it kept pace: its real-time factor (at most 1, as paced) and
    // its largest lag, within max_lag (else it would have ended failed).
    let rtf = report
        .outcome
        .realtime_factor
        .expect("a realtime run reports its factor");
    assert!(rtf > 0.5 && rtf <= 1.0 + 1e-9, "real-time factor {rtf}");
    let lag = report.outcome.max_lag.expect("and its largest lag");
    assert!((0.0..=0.1).contains(&lag), "max lag {lag} s");
    assert!(
        report.outcome.reason.contains("real-time factor"),
        "{}",
        report.outcome.reason
    );
    eprintln!("realtime: {}", report.outcome.reason);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_readme_chain_where_the_goal_client_knows_only_the_plant_works() {
    let (dir, reference) = reference("chain").await;
    let record = dir.join("chain.jsonl");
    let mesh = Mesh::new("t-chain", 5);
    let m = &mesh.0;
    let rec = record.to_str().expect("utf8");
    // As in the README: each connects to the ones started before it; the client only to the plant.
    let spawn = |i: usize, cmd: &str, to: &[usize], extra: &[&str]| {
        m.spawn_with(i, &[cmd], m.flags_to(i, to), extra, Some(&dir))
            .expect("spawn")
    };
    let _p = spawn(0, "planner", &[], &[]);
    let _d = spawn(1, "dynamics", &[0], &[]);
    let mut b = spawn(2, "bridge", &[0, 1], &["--record", rec]);
    let _pl = spawn(
        3,
        "plant",
        &[0, 1, 2],
        &[
            "--start",
            "on-goal",
            "--stop-at-rest",
            "--wait-for",
            "bridge",
        ],
    );
    let flags = common::goal_flags(GOAL, Some(DURATION));
    let mut g = spawn(4, "goal", &[3], &common::strs(&flags));
    let status = g
        .wait_timeout(Duration::from_secs(240))
        .expect("goal client finishes");
    assert!(status.success(), "logs in {}", dir.display());
    assert_exits_ok(&mut b, &dir);
    assert_bit_identical(&reference, &read_record(&record));
}
