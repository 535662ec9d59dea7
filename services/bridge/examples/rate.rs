//! The step rate the bridge sustains: a fake plant and dynamics (one Zenoh peer) publish
//! `JointState k` and `TorqueCommand k` for N steps as fast as the bridge (another peer, on
//! loopback) takes them — publishers block on congestion, so the rate is the bridge's — then
//! `ClockStatus FINISHED`. The time runs from the first put to `run` returning (every line
//! written and flushed, the Rerun file flushed).
//!
//! Then the same in lockstep: a fake plant publishes `JointState k` and waits for
//! `TorqueCommand k` from a fake dynamics (an echo on a third peer) before step `k+1`, without
//! a bridge, with a recording bridge, and with a bridge also logging to Rerun: the lockstep
//! rate must not drop.
//!
//! ```text
//! cargo run --release -p wmra-bridge --example rate -- [STEPS [ROUNDS]]
//! ```

use std::time::{Duration, Instant};

use wmra_bridge::{open_rerun, Config, Params, RerunSink, APP_ID};
use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, ZenohArgs};
use wmra_proto::v1;

async fn once(label: &str, steps: u64, every: u64, rrd: bool) -> anyhow::Result<f64> {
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
        model: wmra_model::chain::Chain::default(),
        params: Params {
            every,
            history_timeout: 0.0,
            ..Params::default()
        },
        record: Some(jsonl.clone()),
        mcap: None,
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
                applied_tau: Vec::new(),
                latest_goal: None,
            })
            .await?;
        torque_pub.put(&torque_msg(plant.header(), k)).await?;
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
            final_tau: Vec::new(),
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
    Ok(steps as f64 / secs)
}

fn state_msg(h: v1::Header, k: u64) -> v1::JointState {
    let t = k as f64 * 1e-3;
    let s = (t * 3.0).sin();
    v1::JointState {
        header: Some(h),
        step: k,
        t,
        q: vec![1.0 + 0.3 * s, 0.6, 0.9 - 0.2 * s, 0.1 + 0.05 * s],
        qd: vec![0.9 * s, 0.0, -0.6 * s, 0.15 * s],
        tool: None,
        admitted_goals: vec![],
        applied_tau: Vec::new(),
        latest_goal: None,
    }
}

fn torque_msg(h: v1::Header, k: u64) -> v1::TorqueCommand {
    let s = (k as f64 * 3e-3).sin();
    v1::TorqueCommand {
        header: Some(h),
        step: k,
        tau: vec![0.1 * s, 1.2, 0.4, 3.0 * s],
        feedforward: vec![0.1 * s, 1.1, 0.4, 3.0 * s],
        feedback: vec![0.0, 0.1, 0.0, 0.0],
        q_ref: vec![1.0 + 0.3 * s, 0.6, 0.9 - 0.2 * s, 0.1 + 0.05 * s],
        qd_ref: vec![0.9 * s, 0.0, -0.6 * s, 0.15 * s],
        goal_id: 1,
        ..Default::default()
    }
}

/// Lockstep plant/dynamics pair, optionally watched by a bridge (`Some(rrd)`: with Rerun).
async fn lockstep(label: &str, steps: u64, bridge: Option<bool>) -> anyhow::Result<f64> {
    let run = format!("lock-{}", std::process::id());
    let ports = free_local_ports(3)?;
    let eps: Vec<String> = ports.iter().map(|p| tcp_local(*p)).collect();
    let pa = ZenohArgs::loopback(&run, vec![eps[0].clone()], vec![]);
    let da = ZenohArgs::loopback(&run, vec![eps[1].clone()], vec![eps[0].clone()]);
    let ba = ZenohArgs::loopback(
        &run,
        vec![eps[2].clone()],
        vec![eps[0].clone(), eps[1].clone()],
    );
    let plant_s = pa.open().await?;
    let dyn_s = da.open().await?;
    let topics = pa.topics()?;
    let dir = std::env::temp_dir().join(format!("wmra-bridge-lock-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;

    let mut bridge_task = None;
    let mut bridge_session = None;
    if let Some(rrd) = bridge {
        let bs = ba.open().await?;
        let rec = if rrd {
            open_rerun(&RerunSink::Save(dir.join("lock.rrd")), APP_ID)?
        } else {
            None
        };
        let cfg = Config {
            topics: topics.clone(),
            instance: "rate".into(),
            model: wmra_model::chain::Chain::default(),
            params: Params {
                history_timeout: 0.0,
                ..Params::default()
            },
            record: Some(dir.join("lock.jsonl")),
            mcap: None,
            rerun: RerunSink::None,
        };
        let bs2 = bs.clone();
        bridge_task = Some(tokio::spawn(async move {
            wmra_bridge::run(&bs2, cfg, rec, std::future::pending()).await
        }));
        let mut live = Liveness::watch(&plant_s, topics.alive_any("bridge")).await?;
        anyhow::ensure!(live.wait_any(Duration::from_secs(30)).await?, "no bridge");
        bridge_session = Some(bs);
    }

    // The fake dynamics: answer every state with its torque.
    let dynamics = Node::join(&dyn_s, topics.clone(), "dynamics", "rate").await?;
    let states: wmra_bus::Sub<v1::JointState> = dynamics.subscriber(topics.state()).await?;
    let dynamics = dynamics.announce().await?;
    let torque_pub = dynamics.publisher(topics.torque()).await?;
    let echo = tokio::spawn(async move {
        while let Ok(s) = dynamics.recv(&states).await {
            let last = s.step + 1 == steps;
            if torque_pub
                .put(&torque_msg(dynamics.header(), s.step))
                .await
                .is_err()
                || last
            {
                break;
            }
        }
    });
    let plant = Node::join(&plant_s, topics.clone(), "plant", "rate").await?;
    let torques: wmra_bus::Sub<v1::TorqueCommand> = plant.subscriber(topics.torque()).await?;
    let plant = plant.announce().await?;
    let state_pub = plant.publisher(topics.state()).await?;
    let clock_pub = plant.publisher(topics.clock()).await?;
    let mut live = Liveness::watch(&plant_s, topics.alive_any("dynamics")).await?;
    anyhow::ensure!(live.wait_any(Duration::from_secs(30)).await?, "no dynamics");
    tokio::time::sleep(Duration::from_millis(300)).await;

    let start = Instant::now();
    for k in 0..steps {
        state_pub.put(&state_msg(plant.header(), k)).await?;
        loop {
            let c = plant.recv(&torques).await?;
            if c.step == k {
                break;
            }
        }
    }
    let lockstep_secs = start.elapsed().as_secs_f64();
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
            final_tau: Vec::new(),
        })
        .await?;
    let _ = echo.await;
    let mut note = String::new();
    if let Some(task) = bridge_task {
        let summary = task.await??;
        anyhow::ensure!(summary.steps_written == steps, "{summary:?}");
        note = format!(
            "(bridge done {:.3} s after the last step; {} steps logged to Rerun)",
            start.elapsed().as_secs_f64() - lockstep_secs,
            summary.telemetry.steps
        );
    }
    println!(
        "{label:<34} {steps:>7} steps in {lockstep_secs:6.3} s = {:>8.0} steps/s  {note}",
        steps as f64 / lockstep_secs
    );
    let _ = std::fs::remove_dir_all(&dir);
    if let Some(bs) = bridge_session {
        let _ = bs.close().await;
    }
    let _ = dyn_s.close().await;
    let _ = plant_s.close().await;
    Ok(steps as f64 / lockstep_secs)
}

/// CPU time of the logging thread per logged step (`Telemetry::log_step` into an `.rrd`),
/// without Zenoh: (on the calling thread, until the file is closed), microseconds.
fn telemetry_cost(n: u64) -> anyhow::Result<(f64, f64)> {
    let dir = std::env::temp_dir().join(format!("wmra-bridge-cost-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let rec = rerun::RecordingStreamBuilder::new("wmra_cost").save(dir.join("cost.rrd"))?;
    let params = Params {
        workspace: false,
        ..Params::default()
    };
    let mut tel =
        wmra_bridge::Telemetry::new(rec, wmra_model::chain::Chain::default(), params.telemetry());
    tel.start();
    let t0 = Instant::now();
    for k in 0..n {
        let s = (k as f64 * 3e-2).sin();
        let q: wmra_bridge::Joints = [1.0 + 0.3 * s, 0.6, 0.9 - 0.2 * s, 0.1 + 0.05 * s].into();
        let r = wmra_bridge::StepRecord {
            state: wmra_bridge::StateRec {
                step: k * 10,
                t: k as f64 * 1e-2,
                q,
                qd: q,
                tool: None,
            },
            torque: wmra_bridge::TorqueRec {
                step: k * 10,
                tau: q,
                feedforward: Some(q),
                feedback: Some(q),
                q_ref: Some(q),
                qd_ref: Some(q),
                goal_id: 1,
            },
        };
        tel.log_step(&r)?;
    }
    let logged = t0.elapsed().as_secs_f64();
    tel.flush();
    drop(tel);
    let closed = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    Ok((logged / n as f64 * 1e6, closed / n as f64 * 1e6))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 4)]
async fn main() -> anyhow::Result<()> {
    let steps: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(50_000);
    let rounds: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(3);
    // Rounds interleave the configurations, so a busy machine affects them alike.
    let mut thr = vec![Vec::new(); 3];
    let mut lock = vec![Vec::new(); 3];
    for round in 0..rounds {
        println!("round {}:", round + 1);
        thr[0].push(once("bridge alone: JSONL", steps, 10, false).await?);
        thr[1].push(once("bridge alone: JSONL + .rrd, every 10", steps, 10, true).await?);
        thr[2].push(once("bridge alone: JSONL + .rrd, every 1", steps, 1, true).await?);
        lock[0].push(lockstep("lockstep, no bridge", steps, None).await?);
        lock[1].push(lockstep("lockstep + bridge: JSONL", steps, Some(false)).await?);
        lock[2].push(lockstep("lockstep + bridge: JSONL + .rrd /10", steps, Some(true)).await?);
    }
    let (logged, closed) = telemetry_cost(steps / 4)?;
    println!(
        "Rerun cost per logged step: {logged:.1} us on the logging thread, {closed:.1} us until the .rrd is closed"
    );
    println!("median of {rounds} rounds, {steps} steps each (steps/s):");
    for (name, v) in [
        "bridge alone, JSONL only",
        "bridge alone, JSONL + .rrd, every = 10",
        "bridge alone, JSONL + .rrd, every = 1",
    ]
    .iter()
    .zip(thr)
    {
        println!("  {name:<44} {:>8.0}", median(v));
    }
    for (name, v) in [
        "lockstep plant<->dynamics, no bridge",
        "lockstep + bridge (JSONL)",
        "lockstep + bridge (JSONL + .rrd, every = 10)",
    ]
    .iter()
    .zip(lock)
    {
        println!("  {name:<44} {:>8.0}", median(v));
    }
    Ok(())
}
