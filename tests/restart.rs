//! Crash consistency: each service (plant, planner, dynamics, bridge) killed with SIGKILL at a
//! seeded random step of a multi-process run and restarted with the same command line; the
//! record is identical to an uninterrupted run's (`wmra diff` exits 0).
//!
//! One trial per service by default; `WMRA_KILL_TRIALS=20` is the long form (also
//! `tools/kill-restart.sh`), `WMRA_KILL_SEED` picks another seed.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{read_record, scratch, Mesh, Proc};
use rand::{Rng, SeedableRng};
use wmra_proto::v1;
use wmra_sim::embedded::{self, RunOptions};

const GOAL: [f64; 3] = [0.20, 0.30, 0.25];
const DURATION: f64 = 1.5;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The uninterrupted run's record (embedded: all four services in one process).
async fn reference(dir: &Path) -> PathBuf {
    let path = dir.join("reference.jsonl");
    let mut o = RunOptions::new(GOAL);
    o.duration = Some(DURATION);
    o.record = Some(path.clone());
    o.run_id = "t-restart-ref".into();
    o.timeout = Duration::from_secs(240);
    let report = tokio::time::timeout(Duration::from_secs(300), embedded::run(o))
        .await
        .expect("reference run in time")
        .expect("reference run");
    assert!(report.outcome.success, "{}", report.outcome.reason);
    path
}

/// `wmra diff a b`: Ok when identical, else its report.
fn diff(a: &Path, b: &Path) -> Result<(), String> {
    let out = common::wmra()
        .arg("diff")
        .arg(a)
        .arg(b)
        .output()
        .map_err(|e| format!("wmra diff: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("wmra diff {} {}: {text}", a.display(), b.display()))
    }
}

/// The command line of each service in a trial (the restart uses the same one).
struct Lines {
    planner: Vec<String>,
    dynamics: Vec<String>,
    bridge: Vec<String>,
    plant: Vec<String>,
}

fn lines(dir: &Path, record: &Path) -> Lines {
    let s = |p: &Path| p.display().to_string();
    let v = |x: &[&str]| x.iter().map(|a| a.to_string()).collect::<Vec<_>>();
    Lines {
        planner: vec!["--history-dir".into(), s(&dir.join("plans"))],
        dynamics: Vec::new(),
        bridge: vec!["--record".into(), s(record), "--append".into()],
        plant: [
            v(&common::PLANT_ONE_GOAL),
            vec![
                "--resume".into(),
                s(&dir.join("ckpt")),
                "--checkpoint-every".into(),
                "100".into(),
            ],
        ]
        .concat(),
    }
}

fn spawn(mesh: &Mesh, i: usize, service: &str, args: &[String], dir: &Path) -> Proc {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    mesh.spawn(i, service, &a, dir)
}

/// The step of the newest state seen, waiting until it is at least `step` (bounded).
async fn wait_for_step(
    states: &wmra_bus::Sub<v1::JointState>,
    step: u64,
    within: Duration,
) -> Result<u64, String> {
    let deadline = tokio::time::Instant::now() + within;
    let mut last = 0;
    while last < step {
        match tokio::time::timeout_at(deadline, states.recv_raw()).await {
            Ok(Ok(Ok(s))) => last = last.max(s.step),
            Ok(_) => {}
            Err(_) => {
                return Err(format!(
                    "no JointState {step} within {within:?} (last seen {last})"
                ))
            }
        }
    }
    Ok(last)
}

/// One trial: start the four services, send the goal, kill `victim` with SIGKILL once the
/// state of `kill_at` is out, restart it, and compare the record with the reference.
async fn trial(
    victim: &str,
    kill_at: u64,
    n: u64,
    reference: &Path,
    root: &Path,
) -> Result<(), String> {
    let dir = root.join(format!("{victim}-{n}"));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let record = dir.join("record.jsonl");
    let l = lines(&dir, &record);
    let mesh = Mesh::new(&format!("t-kill-{victim}-{n}"), 6);
    let session = mesh.args(5).open().await.map_err(|e| e.to_string())?;
    let topics = mesh.args(5).topics().map_err(|e| e.to_string())?;
    let states = wmra_bus::subscribe::<v1::JointState>(&session, topics.state())
        .await
        .map_err(|e| e.to_string())?;
    let mut procs = [
        spawn(&mesh, 0, "planner", &l.planner, &dir),
        spawn(&mesh, 1, "dynamics", &l.dynamics, &dir),
        spawn(&mesh, 2, "bridge", &l.bridge, &dir),
        spawn(&mesh, 3, "plant", &l.plant, &dir),
    ];
    let flags = common::goal_flags(GOAL, Some(DURATION));
    let mut client = mesh.spawn(4, "goal", &common::strs(&flags), &dir);
    let seen = wait_for_step(&states, kill_at, Duration::from_secs(120)).await?;
    let (i, args) = match victim {
        "planner" => (0, &l.planner),
        "dynamics" => (1, &l.dynamics),
        "bridge" => (2, &l.bridge),
        _ => (3, &l.plant),
    };
    procs[i].kill();
    let killed_at = Instant::now();
    procs[i] = spawn(&mesh, i, victim, args, &dir);
    if victim == "planner" {
        // The restarted planner serves the run's plan again from its --history-dir.
        let answers = tokio::time::timeout(Duration::from_secs(30), async {
            loop {
                let a = wmra_bus::query_all::<v1::PlanResult>(
                    &session,
                    &topics.plan_history("default"),
                    Duration::from_secs(2),
                )
                .await
                .map_err(|e| e.to_string())?;
                if !a.ok.is_empty() {
                    return Ok::<_, String>(a.ok);
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
        .await
        .map_err(|_| "the restarted planner served no history within 30 s".to_string())??;
        if !answers.iter().any(|r| r.goal_id == 1) {
            return Err(format!(
                "the restarted planner's history lacks goal 1: {answers:?}"
            ));
        }
    }
    let status = client
        .wait_timeout(Duration::from_secs(240))
        .ok_or("the goal client did not finish within 240 s")?;
    if !status.success() {
        return Err(format!("goal client failed, logs in {}", dir.display()));
    }
    for p in procs[2..4].iter_mut() {
        let s = p.wait_timeout(Duration::from_secs(60));
        if !s.is_some_and(|s| s.success()) {
            return Err(format!(
                "{} did not exit 0, logs in {}",
                p.name,
                dir.display()
            ));
        }
    }
    let _ = session.close().await;
    // The restarted service really took the restart path.
    let log = std::fs::read_to_string(dir.join(format!("{victim}-{i}.log"))).unwrap_or_default();
    let said = match victim {
        "plant" => "plant resuming from its checkpoint",
        "bridge" => "steps fetched from the plant's history",
        "planner" => "plan history",
        _ => "dynamics ready",
    };
    if !log.contains(said) {
        return Err(format!(
            "the restarted {victim} did not log {said:?}: {log}"
        ));
    }
    diff(reference, &record)?;
    let lines = read_record(&record);
    println!(
        "{victim}: killed at step {seen} (asked {kill_at}), the run ended {:.0} ms after the kill, {} lines identical",
        killed_at.elapsed().as_secs_f64() * 1e3,
        lines.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn any_service_killed_and_restarted_leaves_the_record_identical() {
    let root = scratch("restart");
    let reference = reference(&root).await;
    let steps = read_record(&reference).len() as u64;
    let trials = env_u64("WMRA_KILL_TRIALS", 1);
    let mut rng = rand::rngs::StdRng::seed_from_u64(env_u64("WMRA_KILL_SEED", 14));
    let mut failures = Vec::new();
    let started = Instant::now();
    for victim in ["plant", "planner", "dynamics", "bridge"] {
        let mut ok = 0;
        for n in 0..trials {
            // A step inside the run (the motion lasts the first ~1500 of ~`steps`).
            let kill_at = rng.random_range(20..steps * 3 / 4);
            match trial(victim, kill_at, n, &reference, &root).await {
                Ok(()) => ok += 1,
                Err(e) => failures.push(format!("{victim} trial {n} (step {kill_at}): {e}")),
            }
        }
        println!("{victim}: {ok}/{trials} records identical to the uninterrupted run");
    }
    println!(
        "{} trials in {:.1} s",
        4 * trials,
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{failures:#?}");
}
