//! The step rate the bridge sustains: a fake plant and dynamics (one Zenoh peer) publish
//! `JointState k` and `TorqueCommand k` for N steps as fast as the bridge (another peer, on
//! loopback) takes them — publishers block on congestion, so the rate is the bridge's — then
//! `ClockStatus FINISHED`. The time runs from the first put to `run` returning (every line
//! written and flushed, the Rerun file flushed).
//!
//! ```text
//! cargo run --release -p wmra-bridge --example rate -- [STEPS]
//! ```

use std::time::{Duration, Instant};

use wmra_bridge::{open_rerun, Config, Params, RerunSink, APP_ID};
use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, ZenohArgs};
use wmra_proto::v1;

async fn once(label: &str, steps: u64, every: u64, rrd: bool) -> anyhow::Result<()> {
    let run = format!("rate-{}", std::process::id());
    let ports = free_local_ports(2)?;
    let a = ZenohArgs::loopback(&run, vec![tcp_local(ports[0])], vec![]);
    let b = ZenohArgs::loopback(&run, vec![tcp_local(ports[1])], vec![tcp_local(ports[0])]);
    let sa = a.open().await?;
    let sb = b.open().await?;
    let topics = a.topics()?;
    let dir = std::env::temp_dir().join(format!("wmra-bridge-rate-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let jsonl = dir.join("rate.jsonl");
    let rrd_path = dir.join("rate.rrd");
    let rec = if rrd {
        open_rerun(&RerunSink::Save(rrd_path.clone()), APP_ID)?
    } else {
        None
    };
    let cfg = Config {
        topics: topics.clone(),
        instance: "rate".into(),
        model: wmra_model::Model::default(),
        params: Params {
            every,
            history_timeout: 0.0,
            ..Params::default()
        },
        record: Some(jsonl.clone()),
        rerun: RerunSink::None,
    };
    let sa2 = sa.clone();
    let bridge =
        tokio::spawn(async move { wmra_bridge::run(&sa2, cfg, rec, std::future::pending()).await });
    let mut live = Liveness::watch(&sb, topics.alive_any("bridge")).await?;
    anyhow::ensure!(live.wait_any(Duration::from_secs(30)).await?, "no bridge");
    tokio::time::sleep(Duration::from_millis(300)).await;

    let plant = Node::join(&sb, topics.clone(), "plant", "rate")
        .await?
        .announce()
        .await?;
    let state_pub = plant.publisher(topics.state()).await?;
    let torque_pub = plant.publisher(topics.torque()).await?;
    let clock_pub = plant.publisher(topics.clock()).await?;
    let start = Instant::now();
    for k in 0..steps {
        let t = k as f64 * 1e-3;
        let s = (t * 3.0).sin();
        state_pub
            .put(&v1::JointState {
                header: Some(plant.header()),
                step: k,
                t,
                q: vec![1.0 + 0.3 * s, 0.6, 0.9 - 0.2 * s, 0.1 + 0.05 * s],
                qd: vec![0.9 * s, 0.0, -0.6 * s, 0.15 * s],
                tool: None,
                admitted_goals: vec![],
            })
            .await?;
        torque_pub
            .put(&v1::TorqueCommand {
                header: Some(plant.header()),
                step: k,
                tau: vec![0.1 * s, 1.2, 0.4, 3.0 * s],
                feedforward: vec![0.1 * s, 1.1, 0.4, 3.0 * s],
                feedback: vec![0.0, 0.1, 0.0, 0.0],
                q_ref: vec![1.0 + 0.3 * s, 0.6, 0.9 - 0.2 * s, 0.1 + 0.05 * s],
                qd_ref: vec![0.9 * s, 0.0, -0.6 * s, 0.15 * s],
                goal_id: 1,
            })
            .await?;
    }
    clock_pub
        .put(&v1::ClockStatus {
            header: Some(plant.header()),
            mode: v1::ClockMode::Lockstep as i32,
            phase: v1::ClockPhase::Finished as i32,
            step: steps - 1,
            t: (steps - 1) as f64 * 1e-3,
            reason: "rate test".into(),
            missed_deadlines: 0,
            success: true,
        })
        .await?;
    let summary = bridge.await??;
    let secs = start.elapsed().as_secs_f64();
    anyhow::ensure!(summary.steps_written == steps, "{summary:?}");
    let lines = std::fs::read_to_string(&jsonl)?.lines().count() as u64;
    anyhow::ensure!(lines == steps, "{lines} lines for {steps} steps");
    let rrd_size = std::fs::metadata(&rrd_path).map(|m| m.len()).unwrap_or(0);
    println!(
        "{label:<34} {steps:>7} steps in {secs:6.3} s = {:>8.0} steps/s  (logged {} steps to Rerun, .rrd {:.1} MB)",
        steps as f64 / secs,
        summary.telemetry.steps,
        rrd_size as f64 / 1e6
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = sb.close().await;
    let _ = sa.close().await;
    Ok(())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 4)]
async fn main() -> anyhow::Result<()> {
    let steps: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(50_000);
    once("JSONL only", steps, 10, false).await?;
    once("JSONL + Rerun .rrd, every = 10", steps, 10, true).await?;
    once("JSONL + Rerun .rrd, every = 1", steps, 1, true).await?;
    Ok(())
}
