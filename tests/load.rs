//! Load: 8 runs with distinct run ids at once on one Zenoh router, every
//! service its own process, each record identical (`wmra diff`) to the same run alone; and
//! the soak's short form (`wmra bench soak`, the long form is 10^6 steps: BENCHMARKS.md) with a
//! goal storm beside it: one line per step, memory and rates reported, refusals counted.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use wmra_harness::routed::{self, Client, Router};
use wmra_proto::topics::Topics;

const GOAL: [f64; 3] = [0.20, 0.30, 0.25];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eight_runs_at_once_on_one_router_each_identical_to_the_run_alone() {
    let n: usize = std::env::var("WMRA_LOAD_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let dir = common::scratch("load");
    let exe = Path::new(env!("CARGO_BIN_EXE_wmra"));
    let router = Router::open().await.expect("router");

    // The run alone.
    let alone = {
        let topics = Topics::new("alone").expect("id");
        let s = router.client("alone").await.expect("session");
        let mut c = Client::join(&s, &topics, "test").await.expect("join");
        let mut run =
            routed::start(exe, &router, "alone", &dir.join("alone.jsonl"), &dir).expect("start");
        c.wait_ready(Duration::from_secs(60)).await.expect("ready");
        c.send_goal(GOAL, 0.5).await.expect("goal");
        let seen = routed::follow(
            &c,
            Instant::now(),
            Duration::from_secs(10),
            Duration::from_secs(60),
        )
        .await
        .expect("the run alone");
        routed::finish(&mut run, Duration::from_secs(30))
            .await
            .expect("finish");
        seen.finished_step
    };

    // n runs at once.
    let mut runs = Vec::new();
    let mut clients = Vec::new();
    for i in 0..n {
        let id = format!("load-{i}");
        let topics = Topics::new(&id).expect("id");
        let s = router.client(&id).await.expect("session");
        let c = Client::join(&s, &topics, "test").await.expect("join");
        runs.push(
            routed::start(exe, &router, &id, &dir.join(format!("{id}.jsonl")), &dir)
                .expect("start"),
        );
        clients.push((s, c));
    }
    for (_, c) in clients.iter_mut() {
        c.wait_ready(Duration::from_secs(120)).await.expect("ready");
    }
    let sent = Instant::now();
    for (_, c) in &clients {
        c.send_goal(GOAL, 0.5).await.expect("goal");
    }
    let follows = clients
        .iter()
        .map(|(_, c)| routed::follow(c, sent, Duration::from_secs(30), Duration::from_secs(300)));
    let seen = futures_join(follows).await;
    for (i, s) in seen.into_iter().enumerate() {
        let s = s.unwrap_or_else(|e| panic!("run load-{i}: {e:#} (logs in {})", dir.display()));
        assert_eq!(s.finished_step, alone, "run load-{i}");
    }
    eprintln!(
        "{n} runs at once: all finished {:.1} s after their goals",
        sent.elapsed().as_secs_f64()
    );
    for run in runs.iter_mut() {
        routed::finish(run, Duration::from_secs(60))
            .await
            .expect("finish");
    }
    for i in 0..n {
        let out = common::wmra()
            .arg("diff")
            .arg(dir.join("alone.jsonl"))
            .arg(dir.join(format!("load-{i}.jsonl")))
            .output()
            .expect("wmra diff");
        assert!(
            out.status.success(),
            "load-{i}: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    for (s, _) in clients {
        let _ = s.close().await;
    }
    let _ = router.session.close().await;
}

/// Await every future, in order (they run concurrently).
async fn futures_join<F: std::future::Future>(fs: impl Iterator<Item = F>) -> Vec<F::Output> {
    let mut pinned: Vec<_> = fs.map(Box::pin).collect();
    let mut results: Vec<Option<F::Output>> = (0..pinned.len()).map(|_| None).collect();
    std::future::poll_fn(|cx| {
        let mut pending = false;
        for (f, r) in pinned.iter_mut().zip(results.iter_mut()) {
            if r.is_none() {
                match f.as_mut().poll(cx) {
                    std::task::Poll::Ready(v) => *r = Some(v),
                    std::task::Poll::Pending => pending = true,
                }
            }
        }
        if pending {
            std::task::Poll::Pending
        } else {
            std::task::Poll::Ready(())
        }
    })
    .await;
    results.into_iter().flatten().collect()
}

#[test]
fn soak_short_form_with_a_goal_storm_one_line_per_step() {
    let steps: u64 = std::env::var("WMRA_SOAK_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let dir = common::scratch("soak");
    let out = common::wmra()
        .args(["bench", "soak", "--steps", &steps.to_string()])
        .args([
            "--storm",
            "goals",
            "--storm-rate",
            "1000",
            "--timeout",
            "600",
        ])
        .arg("--dir")
        .arg(&dir)
        .output()
        .expect("wmra bench soak");
    assert!(
        out.status.success(),
        "{}{} (logs in {})",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
        dir.display()
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    eprintln!("{r}");
    assert_eq!(r["steps"], steps);
    assert_eq!(r["lines"], steps + 1);
    assert_eq!(r["rss"].as_array().map(Vec::len), Some(4));
    assert!(r["rate_start"].as_f64().is_some_and(|x| x > 0.0), "{r}");
    assert!(r["rate_end"].as_f64().is_some_and(|x| x > 0.0), "{r}");
    let sent = r["storm"]["goals"].as_u64().expect("storm counts");
    let refused: u64 = r["refusals"]
        .as_object()
        .expect("refusals")
        .values()
        .filter_map(|v| v.as_u64())
        .sum();
    assert!(sent > 0 && refused > 0, "{r}");
    assert_eq!(read_lines(&dir.join("soak.jsonl")), steps + 1);
}

fn read_lines(p: &Path) -> u64 {
    common::read_record(p).len() as u64
}

/// `wmra bench lockstep`'s short form over the same-host setting: every round is measured (a
/// raw probe, then a lockstep window between a RESUME and a PAUSE of the plant) and the bench
/// ends on its own. No rate is asserted: the figures are BENCHMARKS.md's.
#[test]
fn bench_lockstep_measures_every_round() {
    let dir = common::scratch("bench-lockstep");
    let out = dir.join("bench.json");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_wmra"))
        .args(["bench", "lockstep", "--rounds", "2", "--window", "0.3"])
        .args(["--roundtrips", "200", "--link", "unix", "--config"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/same-host.json5"))
        .args(["--worker-threads", "1", "--against-default"])
        .stdout(std::fs::File::create(&out).expect("bench.json"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn wmra bench lockstep");
    let mut p = wmra_harness::procs::Proc {
        name: "bench lockstep".into(),
        child,
    };
    let status = p
        .wait_timeout(Duration::from_secs(180))
        .expect("wmra bench lockstep ends within 180 s");
    assert!(status.success(), "wmra bench lockstep: {status}");
    let text = std::fs::read_to_string(&out).expect("read bench.json");
    let r: serde_json::Value = serde_json::from_str(text.trim()).expect("one JSON object");
    let rounds = r["rounds"].as_array().expect("rounds");
    assert_eq!(rounds.len(), 2, "{r}");
    for round in rounds {
        assert!(round["steps"].as_u64().expect("steps") > 0, "{round}");
        for k in [
            "lockstep_steps_per_s",
            "zenoh_roundtrips_per_s",
            "ratio",
            "default_steps_per_s",
        ] {
            let v = round[k].as_f64().expect(k);
            assert!(v.is_finite() && v > 0.0, "{k} = {v} in {round}");
        }
    }
    for k in ["default_steps_per_s", "speedup"] {
        let v = r[k].as_f64().expect(k);
        assert!(v.is_finite() && v > 0.0, "{k} = {v} in {r}");
    }
    assert!(
        r["setting"]
            .as_str()
            .is_some_and(|s| s.contains("--worker-threads 1")),
        "{r}"
    );
    assert_eq!(
        r["steps"].as_u64(),
        Some(rounds.iter().filter_map(|x| x["steps"].as_u64()).sum()),
        "{r}"
    );
    println!("bench lockstep short form: {r}");
}
