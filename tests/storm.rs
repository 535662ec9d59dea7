//! Refusals never stall the run (ARCHITECTURE.md, item 8), over one Zenoh
//! router with every service its own process: a client publishing random bytes and
//! wrong-but-valid messages on every key of the run at a high rate (`wmra_harness::storm`) while a
//! goal is sent and the run goes on; the goal is admitted, the run finishes, the record is
//! identical (`wmra diff`) to a quiet run's, and the refusals are counted in the Events.
//! Also the goal storm (1000 goals/s), the torque storm (wrong steps, duplicates, other
//! runs' epochs), the Event storm (nonsense, and the plant's words about goal 1 of an earlier
//! run) and the plan storm (PlanResults for the run's goal that miss one address); under each
//! the goal is admitted within 1 s. The long form at 50 000 messages/s:
//! `WMRA_STORM_RATE=50000 WMRA_STORM_ONE_KEY_RATE=50000 cargo test --release --test storm --
//! --nocapture` (BENCHMARKS.md).

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use wmra_harness::routed::{self, Client, Router};
use wmra_harness::storm::{self, Kinds, StormStop};
use wmra_proto::topics::Topics;

const GOAL: [f64; 3] = [0.20, 0.30, 0.25];
const DURATION: f64 = 1.0;

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// One run on `router` under `run_id`, with a storm of `kinds` at `rate` beside it from
/// 0.5 s before its goal until it finishes; returns what the client saw and what the storm
/// sent.
async fn one_run(
    router: &Router,
    run_id: &str,
    dir: &Path,
    storm: Option<(Kinds, f64)>,
) -> (routed::Seen, Option<storm::StormCounts>) {
    let exe = Path::new(env!("CARGO_BIN_EXE_wmra"));
    let record = dir.join(format!("{run_id}.jsonl"));
    let topics = Topics::new(run_id).expect("run id");
    let session = router.client(run_id).await.expect("client session");
    let mut client = Client::join(&session, &topics, "test").await.expect("join");
    let mut run = routed::start(exe, router, run_id, &record, dir).expect("services");
    client
        .wait_ready(Duration::from_secs(60))
        .await
        .expect("the run comes up");
    let stop = StormStop::default();
    let storm_task = storm.map(|(kinds, rate)| {
        let (s, t, stop) = (session.clone(), topics.clone(), stop.clone());
        let epoch = client.epoch();
        tokio::spawn(async move { storm::storm(&s, &t, epoch, kinds, rate, 14, stop).await })
    });
    if storm_task.is_some() {
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let sent = Instant::now();
    client.send_goal(GOAL, DURATION).await.expect("goal");
    let seen = routed::follow(
        &client,
        sent,
        Duration::from_secs(10),
        Duration::from_secs(90),
    )
    .await;
    stop.stop();
    let counts = match storm_task {
        Some(t) => Some(
            tokio::time::timeout(Duration::from_secs(10), t)
                .await
                .expect("the storm stops")
                .expect("no panic")
                .expect("storm"),
        ),
        None => None,
    };
    let mut seen =
        seen.unwrap_or_else(|e| panic!("run {run_id}: {e:#} (logs in {})", dir.display()));
    if counts.is_some() {
        // What the services folded in during the last second comes a second later, or when
        // they stop.
        routed::count_refusals(&client, Duration::from_secs(3), &mut seen.refusals)
            .await
            .expect("events");
    }
    routed::finish(&mut run, Duration::from_secs(30))
        .await
        .unwrap_or_else(|e| panic!("run {run_id}: {e:#} (logs in {})", dir.display()));
    let _ = session.close().await;
    (seen, counts)
}

fn diff(dir: &Path, a: &str, b: &str) {
    let out = common::wmra()
        .arg("diff")
        .arg(dir.join(format!("{a}.jsonl")))
        .arg(dir.join(format!("{b}.jsonl")))
        .output()
        .expect("wmra diff");
    assert!(
        out.status.success(),
        "{a} vs {b}: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_storm_leaves_the_record_identical_to_a_quiet_run_and_the_goal_admitted_within_1_s() {
    let dir = common::scratch("storm");
    let router = Router::open().await.expect("router");
    let rate = env_f64("WMRA_STORM_RATE", 19_000.0);
    let (quiet, _) = one_run(&router, "quiet", &dir, None).await;
    eprintln!("quiet: {quiet:?}");

    // The short form (CI); WMRA_STORM_ONE_KEY_RATE sets the one-key storms' rate too (the
    // long form: `WMRA_STORM_RATE=50000 WMRA_STORM_ONE_KEY_RATE=50000`, release).
    let one_key = |default: f64| env_f64("WMRA_STORM_ONE_KEY_RATE", default);
    for (name, kinds, rate) in [
        ("storm-all", Kinds::All, rate),
        ("storm-goals", Kinds::Goals, one_key(1000.0)),
        ("storm-torques", Kinds::Torques, one_key(rate.min(5000.0))),
        ("storm-events", Kinds::Events, one_key(5000.0)),
        // PlanResults for the run's own goal that miss one address (schema, epoch, step,
        // planner, sender): none ends, delays or alters the goal.
        ("storm-plans-1", Kinds::Plans, 1.0),
        ("storm-plans-1000", Kinds::Plans, 1000.0),
    ] {
        let (seen, counts) = one_run(&router, name, &dir, Some((kinds, rate))).await;
        let counts = counts.expect("storm counts");
        eprintln!("{name}: sent {counts:?}; saw {seen:?}");
        diff(&dir, "quiet", name);
        assert_eq!(seen.finished_step, quiet.finished_step, "{name}");
        assert!(
            seen.admitted_after_s < 1.0,
            "{name}: the goal was admitted {} s after it was sent",
            seen.admitted_after_s
        );
        let refusals: u64 = seen.refusals.values().sum();
        // Every storm message on goal is refused with an Event (folded or not); above a few
        // thousand a second the storm's own publisher drops some (congestion control `Drop`).
        if kinds == Kinds::Goals && rate <= 5000.0 {
            let goal_refusals = seen.refusals.get("goal_refused").copied().unwrap_or(0)
                + seen.refusals.get("decode_error").copied().unwrap_or(0)
                + seen.refusals.get("schema_mismatch").copied().unwrap_or(0);
            assert!(
                goal_refusals * 10 >= counts.goals * 5,
                "{name}: {goal_refusals} refusals counted for {} storm goals: {:?}",
                counts.goals,
                seen.refusals
            );
        }
        if kinds == Kinds::Plans {
            // Every one is refused where it lands: by the bus's decode (schema, sender) or by
            // the dynamics service (earlier epoch, another step, another planner).
            let plan_refusals: u64 = ["unaddressed_plan", "schema_mismatch", "foreign_source"]
                .iter()
                .map(|c| seen.refusals.get(*c).copied().unwrap_or(0))
                .sum();
            assert!(counts.plans > 0, "{name}: no plan sent");
            assert!(
                plan_refusals > 0 && !seen.refusals.contains_key("plan_refused"),
                "{name}: {plan_refusals} plan refusals counted for {} storm plans: {:?}",
                counts.plans,
                seen.refusals
            );
        }
        assert!(
            refusals > 0,
            "{name}: no refusal counted: {:?}",
            seen.refusals
        );
    }
    let _ = router.session.close().await;
}
