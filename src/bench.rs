//! `wmra bench model`: nanoseconds per call of the model kernels on random states, after a
//! warm-up, printed as one JSON object. (The criterion benches in `crates/model/benches` are the
//! careful measurement; this is the quick one other programs can call.)

use std::hint::black_box;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use wmra_model::integrator::{rk4_step, State};
use wmra_model::{dynamics, Model, Vector4, NDOF};

/// ns per call of each kernel.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModelBench {
    /// `dynamics::inverse_dynamics`.
    pub inverse_dynamics_ns: f64,
    /// `dynamics::forward_dynamics`.
    pub forward_dynamics_ns: f64,
    /// `integrator::rk4_step` (four forward-dynamics evaluations).
    pub rk4_step_ns: f64,
}

/// Random in-limit states (seeded: the same every run).
pub fn random_states(
    model: &Model,
    n: usize,
    seed: u64,
) -> Vec<(Vector4<f64>, Vector4<f64>, Vector4<f64>)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let lim = model.limits().position;
    (0..n)
        .map(|_| {
            let mut q = Vector4::zeros();
            let mut qd = Vector4::zeros();
            let mut u = Vector4::zeros();
            for i in 0..NDOF {
                q[i] = rng.random_range(lim[i].min..=lim[i].max);
                qd[i] = rng.random_range(-1.0..=1.0);
                u[i] = rng.random_range(-1.0..=1.0);
            }
            (q, qd, u)
        })
        .collect()
}

fn time_per_call(budget: Duration, mut f: impl FnMut(usize)) -> f64 {
    // Warm-up, then batches until the budget is spent.
    for i in 0..10_000 {
        f(i);
    }
    let start = Instant::now();
    let mut calls = 0usize;
    while start.elapsed() < budget {
        for _ in 0..10_000 {
            f(calls);
            calls += 1;
        }
    }
    start.elapsed().as_nanos() as f64 / calls as f64
}

/// Measure, spending about `budget` on each kernel.
pub fn run(model: &Model, budget: Duration) -> ModelBench {
    let states = random_states(model, 1024, 7);
    let n = states.len();
    let inverse_dynamics_ns = time_per_call(budget, |i| {
        let (q, qd, qdd) = &states[i % n];
        black_box(dynamics::inverse_dynamics(
            model,
            black_box(q),
            black_box(qd),
            black_box(qdd),
        ));
    });
    let forward_dynamics_ns = time_per_call(budget, |i| {
        let (q, qd, tau) = &states[i % n];
        let _ = black_box(dynamics::forward_dynamics(
            model,
            black_box(q),
            black_box(qd),
            black_box(tau),
        ));
    });
    let rk4_step_ns = time_per_call(budget, |i| {
        let (q, qd, tau) = &states[i % n];
        let s = State { q: *q, qd: *qd };
        let _ = black_box(rk4_step(model, black_box(&s), black_box(tau), 1e-3));
    });
    ModelBench {
        inverse_dynamics_ns,
        forward_dynamics_ns,
        rk4_step_ns,
    }
}

/// `wmra bench lockstep`: lockstep steps per second with planner, dynamics and plant in three
/// processes, next to the raw Zenoh round-trip rate of the same payload in the same run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LockstepBench {
    /// Plant steps in the measured run.
    pub steps: u64,
    /// Lockstep steps per wall second (state → torque → integrate).
    pub lockstep_steps_per_s: f64,
    /// Raw ping/pong round trips per second between two processes, JointState-sized payload.
    pub zenoh_roundtrips_per_s: f64,
    /// Payload of the round-trip probe, bytes.
    pub payload_bytes: usize,
    /// `lockstep_steps_per_s / zenoh_roundtrips_per_s`.
    pub ratio: f64,
}

/// A JointState as the plant publishes it mid-run (for the probe's payload size).
fn typical_state() -> wmra_proto::v1::JointState {
    wmra_proto::v1::JointState {
        header: Some(wmra_proto::header("plant/main")),
        step: 123_456,
        t: 123.456,
        q: vec![
            1.234_567_890_123,
            0.723_456_789_012,
            1.312_345_678_901,
            0.271_234_567_890,
        ],
        qd: vec![
            0.012_345_678_9,
            -0.023_456_789_01,
            0.034_567_890_12,
            0.045_678_901_23,
        ],
        tool: Some(wmra_proto::check::to_vec3([
            0.123_456_789,
            0.234_567_89,
            0.345_678_9,
        ])),
        admitted_goals: vec![],
        applied_tau: vec![
            0.123_456_789_01,
            0.234_567_890_12,
            0.345_678_901_23,
            0.456_789_012_34,
        ],
        latest_goal: None,
    }
}

/// The echo side of the round-trip probe: republish every ping as a pong until shutdown.
pub async fn pong(zenoh: &wmra_bus::ZenohArgs) -> anyhow::Result<()> {
    let topics = zenoh.topics()?;
    let session = zenoh.open().await?;
    let b = wmra_bus::Node::join(&session, topics.clone(), "cli", "pong").await?;
    let sub = session
        .declare_subscriber(topics.bench_ping())
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let _node = b.announce().await?;
    let publ = session
        .declare_publisher(topics.bench_pong())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    tokio::select! {
        _ = wmra_bus::shutdown_signal() => {}
        r = async {
            while let Ok(s) = sub.recv_async().await {
                publ.put(s.payload().clone()).await.map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            anyhow::Ok(())
        } => r?,
    }
    let _ = session.close().await;
    Ok(())
}

/// How long a killed benchmark process may take to exit.
const STOP_WITHIN: std::time::Duration = std::time::Duration::from_secs(10);

/// Run the lockstep benchmark with `exe` (the wmra binary) for a motion of `sim_seconds`.
pub async fn lockstep(
    exe: &std::path::Path,
    sim_seconds: f64,
    roundtrips: u64,
    link: crate::procs::Link,
    config: Option<std::path::PathBuf>,
) -> anyhow::Result<LockstepBench> {
    use anyhow::Context;
    use wmra_proto::v1;
    let mut mesh = crate::procs::Mesh::new(exe, "bench", 5)?;
    mesh.rust_log = "warn".into();
    mesh.link = link;
    mesh.config = config;
    let topics = mesh.args(3).topics()?;
    let session = mesh.args(3).open().await?;
    let clock = wmra_bus::subscribe::<v1::ClockStatus>(&session, topics.clock()).await?;
    let b = wmra_bus::Node::join(&session, topics.clone(), "cli", "bench").await?;
    let node = b.announce().await?;
    let goal_pub = node.publisher(topics.goal()).await?;
    let mut procs = vec![
        mesh.spawn(0, &["planner"], &[], None)?,
        mesh.spawn(1, &["dynamics"], &[], None)?,
        mesh.spawn(
            2,
            &["plant"],
            &["--start", "on-goal", "--stop-at-rest"],
            None,
        )?,
    ];
    let run = async {
        for who in ["planner", "dynamics", "plant"] {
            let mut l = wmra_bus::Liveness::watch(&session, topics.alive_any(who)).await?;
            if !l.wait_any(std::time::Duration::from_secs(30)).await? {
                anyhow::bail!("{who} did not start");
            }
        }
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        goal_pub
            .put(&v1::Goal {
                header: Some(node.header()),
                id: 1,
                target: Some(wmra_proto::check::to_vec3([0.20, 0.30, 0.25])),
                duration: Some(sim_seconds),
                start_time: Some(0.0),
                ..Default::default()
            })
            .await?;
        let mut t_start = None;
        let finished = tokio::time::timeout(std::time::Duration::from_secs(600), async {
            loop {
                let c = node.recv(&clock).await?;
                if c.phase == v1::ClockPhase::Running as i32 && t_start.is_none() {
                    t_start = Some((std::time::Instant::now(), c.step));
                }
                if c.phase == v1::ClockPhase::Finished as i32 {
                    return anyhow::Ok((std::time::Instant::now(), c));
                }
            }
        })
        .await
        .context("the lockstep run did not finish within 600 s")??;
        let (t0, s0) = t_start.context("no RUNNING status seen")?;
        let steps = finished.1.step - s0;
        anyhow::Ok((
            steps,
            steps as f64 / finished.0.duration_since(t0).as_secs_f64(),
        ))
    }
    .await;
    let (steps, lockstep_steps_per_s) = stop_all(&mut procs, run).await?;

    // Raw round trips of the same payload between this process and an echo process.
    let payload = wmra_proto::encode(&typical_state());
    let mut echo = [mesh.spawn(4, &["bench", "pong"], &[], None)?];
    let probe = async {
        let mut l = wmra_bus::Liveness::watch(&session, topics.alive("cli", "pong")).await?;
        if !l.wait_any(std::time::Duration::from_secs(30)).await? {
            anyhow::bail!("the echo process did not start");
        }
        let pongs = session
            .declare_subscriber(topics.bench_pong())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let ping = session
            .declare_publisher(topics.bench_ping())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        let warmup = 1000;
        let mut started = std::time::Instant::now();
        for i in 0..(warmup + roundtrips) {
            if i == warmup {
                started = std::time::Instant::now();
            }
            ping.put(payload.clone())
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            tokio::time::timeout(std::time::Duration::from_secs(10), pongs.recv_async())
                .await
                .context("pong timed out")?
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        anyhow::Ok(roundtrips as f64 / started.elapsed().as_secs_f64())
    }
    .await;
    let zenoh_roundtrips_per_s = stop_all(&mut echo, probe).await?;
    let _ = session.close().await;
    Ok(LockstepBench {
        steps,
        lockstep_steps_per_s,
        zenoh_roundtrips_per_s,
        payload_bytes: payload.len(),
        ratio: lockstep_steps_per_s / zenoh_roundtrips_per_s,
    })
}

/// Stop every process (each within [`STOP_WITHIN`], without blocking the runtime), then return
/// `result`: its error first, else the first process that would not stop.
async fn stop_all<T>(
    procs: &mut [crate::procs::Proc],
    result: anyhow::Result<T>,
) -> anyhow::Result<T> {
    let mut stopped = Ok(());
    for p in procs.iter_mut() {
        if let Err(e) = p.stop(STOP_WITHIN).await {
            stopped = stopped.and(Err(e));
        }
    }
    let value = result?;
    stopped?;
    Ok(value)
}

/// `wmra bench fused`: fused lockstep steps per second.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FusedBench {
    /// Steps of each run.
    pub steps: u64,
    /// Median steps per wall second without a record.
    pub steps_per_s: f64,
    /// Median steps per wall second writing the JSONL record to a file.
    pub steps_per_s_recording: f64,
    /// Bytes of one record.
    pub record_bytes: u64,
}

/// Run the default goal fused `runs` times without and with a record.
pub fn fused(sim_seconds: f64, runs: u32) -> anyhow::Result<FusedBench> {
    use anyhow::Context;
    let dir = std::env::temp_dir().join(format!("wmra-bench-fused-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let record = dir.join("run.jsonl");
    let mut o = crate::embedded::RunOptions::new([0.20, 0.30, 0.25]);
    o.duration = Some(sim_seconds);
    let mut plain = Vec::new();
    let mut recording = Vec::new();
    let mut steps = 0;
    for _ in 0..runs {
        o.record = None;
        let r = crate::fused::run(&o)?;
        steps = r.recorded_steps;
        plain.push(r.recorded_steps as f64 / r.wall_seconds);
        o.record = Some(record.clone());
        let r = crate::fused::run(&o)?;
        recording.push(r.recorded_steps as f64 / r.wall_seconds);
    }
    let bytes = std::fs::metadata(&record).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_dir_all(&dir);
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok(FusedBench {
        steps,
        steps_per_s: median(&mut plain),
        steps_per_s_recording: median(&mut recording),
        record_bytes: bytes,
    })
}
