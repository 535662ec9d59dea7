//! `wmra bench model`: nanoseconds per call of the model kernels on random states, after a
//! warm-up, printed as one JSON object. (The criterion benches in `crates/model/benches` are the
//! careful measurement; this is the quick one other programs can call.)

use std::hint::black_box;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use wmra_model::chain::integrator::{rk4_step, ChainState};
use wmra_model::chain::{dynamics, Chain};
use wmra_model::Vector5;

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

/// A state `(q, qd, u)` of a chain; slot 4 is zero without a rail.
pub type RandomState = (Vector5<f64>, Vector5<f64>, Vector5<f64>);

/// Random in-limit states of the model's DOF (seeded: the same every run; per state the
/// positions, then the rates, then the inputs, each in joint order).
pub fn random_states(model: &Chain, n: usize, seed: u64) -> Vec<RandomState> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let lim = model.position_limits();
    let dof = model.dof();
    (0..n)
        .map(|_| {
            let mut q = Vector5::zeros();
            let mut qd = Vector5::zeros();
            let mut u = Vector5::zeros();
            for i in 0..dof {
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
pub fn run(model: &Chain, budget: Duration) -> ModelBench {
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
        let s = ChainState { q: *q, qd: *qd };
        let _ = black_box(rk4_step(model, black_box(&s), black_box(tau), 1e-3));
    });
    ModelBench {
        inverse_dynamics_ns,
        forward_dynamics_ns,
        rk4_step_ns,
    }
}

/// `wmra bench lockstep`: lockstep steps per second with planner, dynamics and plant in three
/// processes, next to the raw Zenoh round-trip rate of the same payload between two other
/// processes of the same run, measured in alternating rounds so that both see the same machine;
/// with `--against-default`, next to the same three processes in the default setting too (tcp,
/// no config file), whose window follows each round's.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LockstepBench {
    /// The setting measured: link, Zenoh config file, worker threads, and whether Zenoh's
    /// shared memory is built in.
    pub setting: String,
    /// Plant steps in the measured windows, all rounds.
    pub steps: u64,
    /// Median over the rounds of the lockstep steps per wall second (state → torque →
    /// integrate).
    pub lockstep_steps_per_s: f64,
    /// Median over the rounds of the raw ping/pong round trips per second, JointState-sized
    /// payload.
    pub zenoh_roundtrips_per_s: f64,
    /// Payload of the round-trip probe, bytes.
    pub payload_bytes: usize,
    /// Median over the rounds of `lockstep / raw` (each round's pair measured back to back).
    pub ratio: f64,
    /// With `--against-default`: the median of the default setting's lockstep steps/s.
    pub default_steps_per_s: Option<f64>,
    /// With `--against-default`: the median over the rounds of `lockstep / default` (each
    /// round's pair measured back to back).
    pub speedup: Option<f64>,
    /// Each round: its lockstep window and the raw probe just before it.
    pub rounds: Vec<LockstepRound>,
}

/// One round of [`LockstepBench`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LockstepRound {
    /// Plant steps in the lockstep window.
    pub steps: u64,
    /// Lockstep steps per wall second in the window.
    pub lockstep_steps_per_s: f64,
    /// Raw round trips per second just before the window.
    pub zenoh_roundtrips_per_s: f64,
    /// `lockstep_steps_per_s / zenoh_roundtrips_per_s`.
    pub ratio: f64,
    /// The default setting's lockstep steps/s in the window just after (`--against-default`).
    pub default_steps_per_s: Option<f64>,
}

/// How the lockstep benchmark runs: `rounds` times a raw probe of `roundtrips` round trips,
/// then `window` of lockstep between a RESUME and a PAUSE of the plant (then, `against_default`,
/// a window of the default setting's processes).
#[derive(Debug, Clone, PartialEq)]
pub struct LockstepPlan {
    /// Rounds (each a probe and a lockstep window).
    pub rounds: u32,
    /// Wall time of each lockstep window.
    pub window: std::time::Duration,
    /// Raw round trips timed in each round.
    pub roundtrips: u64,
    /// How the processes reach each other.
    pub link: crate::procs::Link,
    /// A Zenoh config every process loads.
    pub config: Option<std::path::PathBuf>,
    /// `--worker-threads` of every process (this one's too, set by the caller).
    pub worker_threads: Option<u16>,
    /// Measure the default setting's processes in the same rounds.
    pub against_default: bool,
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
    let publ = probe_publisher(&session, topics.bench_pong()).await?;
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

/// A publisher of the raw probe (either end): reliable, blocking on congestion, express, at
/// Zenoh's default priority.
async fn probe_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .await
        .map_err(|e| anyhow::anyhow!("declare publisher {key}: {e}"))
}

/// How long a killed benchmark process may take to exit.
const STOP_WITHIN: std::time::Duration = std::time::Duration::from_secs(10);

/// How long the benchmark waits for a process to start or for the plant to answer a command.
const ANSWER_WITHIN: std::time::Duration = std::time::Duration::from_secs(30);

/// The median of `v` (the upper one of an even count; NaN when empty).
fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// One setting's processes of the lockstep benchmark (planner, dynamics, plant, echo) and this
/// process's session on their mesh.
struct Rig {
    procs: Vec<crate::procs::Proc>,
    session: zenoh::Session,
    node: wmra_bus::Node,
    clock: wmra_bus::Sub<wmra_proto::v1::ClockStatus>,
    control: wmra_bus::Pub,
    ping: zenoh::pubsub::Publisher<'static>,
    pongs: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
}

impl Rig {
    /// Start the processes of `mesh`, move them into a lockstep run and pause it.
    async fn start(mesh: &crate::procs::Mesh) -> anyhow::Result<Self> {
        use wmra_proto::v1;
        let topics = mesh.args(3).topics()?;
        let session = mesh.args(3).open().await?;
        let clock = wmra_bus::subscribe::<v1::ClockStatus>(&session, topics.clock()).await?;
        let pongs = session
            .declare_subscriber(topics.bench_pong())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let b = wmra_bus::Node::join(&session, topics.clone(), "cli", "bench").await?;
        let node = b.announce().await?;
        let control = node.publisher(topics.control()).await?;
        let ping = probe_publisher(&session, topics.bench_ping()).await?;
        let mut rig = Self {
            procs: Vec::new(),
            session,
            node,
            clock,
            control,
            ping,
            pongs,
        };
        for (i, cmd) in [
            (0, &["planner"][..]),
            (1, &["dynamics"][..]),
            (2, &["plant", "--start", "on-goal"][..]),
            (4, &["bench", "pong"][..]),
        ] {
            match mesh.spawn(i, cmd, &[], None) {
                Ok(p) => rig.procs.push(p),
                Err(e) => {
                    let e =
                        anyhow::Error::new(e).context(format!("starting `wmra {}`", cmd.join(" ")));
                    return rig.stop(Err(e)).await;
                }
            }
        }
        match rig.warm_up(&topics).await {
            Ok(()) => Ok(rig),
            Err(e) => rig.stop(Err(e)).await,
        }
    }

    async fn warm_up(&self, topics: &wmra_proto::topics::Topics) -> anyhow::Result<()> {
        use wmra_proto::v1;
        for (who, key) in [
            ("planner", topics.alive_any("planner")),
            ("dynamics", topics.alive_any("dynamics")),
            ("plant", topics.alive_any("plant")),
            ("the echo process", topics.alive("cli", "pong")),
        ] {
            let mut l = wmra_bus::Liveness::watch(&self.session, key.clone()).await?;
            if !l.wait_any(ANSWER_WITHIN).await? {
                anyhow::bail!(
                    "{who} did not start: no liveliness token on {key} within {} s",
                    ANSWER_WITHIN.as_secs()
                );
            }
        }
        tokio::time::sleep(wmra_sim::goal::FRESH_PLANT_SETTLE).await;
        let goal = v1::Goal {
            id: 1,
            target: Some(wmra_proto::check::to_vec3([0.20, 0.30, 0.25])),
            duration: Some(2.0),
            start_time: Some(0.0),
            ..Default::default()
        };
        // As `wmra goal` does: the plant's goal_admitted (or its reason), each wait bounded.
        wmra_sim::goal::send_on(&self.session, topics, goal, None).await?;
        self.status(v1::ClockPhase::Running, "the goal").await?;
        // Warm up the lockstep, then hold it; warm up the probe too.
        tokio::time::sleep(std::time::Duration::from_millis(500)).await;
        send_command(&self.node, &self.control, v1::ControlCommand::Pause).await?;
        self.status(v1::ClockPhase::Paused, "PAUSE").await?;
        let payload = wmra_proto::encode(&typical_state());
        for _ in 0..200 {
            round_trip(&self.ping, &self.pongs, &payload).await?;
        }
        Ok(())
    }

    fn status(
        &self,
        phase: wmra_proto::v1::ClockPhase,
        after: &'static str,
    ) -> impl std::future::Future<Output = anyhow::Result<(std::time::Instant, u64)>> + '_ {
        next_status(&self.node, &self.clock, phase, after)
    }

    /// `n` raw round trips of `payload`: round trips per second.
    async fn probe(&self, n: u64, payload: &[u8]) -> anyhow::Result<f64> {
        let started = std::time::Instant::now();
        for _ in 0..n {
            round_trip(&self.ping, &self.pongs, payload).await?;
        }
        Ok(n as f64 / started.elapsed().as_secs_f64())
    }

    /// Lockstep for `window` between a RESUME and a PAUSE: (steps, steps per second).
    async fn window(&self, window: std::time::Duration) -> anyhow::Result<(u64, f64)> {
        use wmra_proto::v1::{ClockPhase, ControlCommand};
        send_command(&self.node, &self.control, ControlCommand::Resume).await?;
        let (t0, s0) = self.status(ClockPhase::Running, "RESUME").await?;
        tokio::time::sleep(window).await;
        send_command(&self.node, &self.control, ControlCommand::Pause).await?;
        let (t1, s1) = self.status(ClockPhase::Paused, "PAUSE").await?;
        let steps = s1.saturating_sub(s0);
        Ok((steps, steps as f64 / t1.duration_since(t0).as_secs_f64()))
    }

    /// Stop the processes and close the session, then return `result` (its error first).
    async fn stop<T>(mut self, result: anyhow::Result<T>) -> anyhow::Result<T> {
        let r = stop_all(&mut self.procs, result).await;
        let _ = self.session.close().await;
        r
    }
}

/// The five members of one setting's benchmark run `run` (planner, dynamics, plant, this
/// process, echo) in the default setting, logging warnings only.
fn bench_mesh(exe: &std::path::Path, run: &str) -> std::io::Result<crate::procs::Mesh> {
    let mut mesh = crate::procs::Mesh::new(exe, run, 5)?;
    mesh.rust_log = "warn".into();
    Ok(mesh)
}

/// Run the lockstep benchmark with `exe` (the wmra binary).
pub async fn lockstep(exe: &std::path::Path, plan: &LockstepPlan) -> anyhow::Result<LockstepBench> {
    let mut mesh = bench_mesh(exe, "bench")?;
    mesh.link = plan.link;
    mesh.config = plan.config.clone();
    mesh.worker_threads = plan.worker_threads;
    let rig = Rig::start(&mesh).await?;
    let default = if plan.against_default {
        match Rig::start(&bench_mesh(exe, "bench-default")?).await {
            Ok(r) => Some(r),
            Err(e) => return rig.stop(Err(e)).await,
        }
    } else {
        None
    };
    let payload = wmra_proto::encode(&typical_state());
    let run = async {
        let mut rounds = Vec::new();
        for _ in 0..plan.rounds {
            let raw = rig.probe(plan.roundtrips, &payload).await?;
            let (steps, lockstep) = rig.window(plan.window).await?;
            let default_steps_per_s = match &default {
                Some(d) => Some(d.window(plan.window).await?.1),
                None => None,
            };
            rounds.push(LockstepRound {
                steps,
                lockstep_steps_per_s: lockstep,
                zenoh_roundtrips_per_s: raw,
                ratio: lockstep / raw,
                default_steps_per_s,
            });
        }
        anyhow::Ok(rounds)
    }
    .await;
    let run = match default {
        Some(d) => d.stop(run).await,
        None => run,
    };
    let rounds = rig.stop(run).await?;
    let of = |f: &dyn Fn(&LockstepRound) -> f64| median(&rounds.iter().map(f).collect::<Vec<_>>());
    let setting = format!(
        "{} link, {}{}{}",
        clap::ValueEnum::to_possible_value(&plan.link)
            .map_or_else(|| format!("{:?}", plan.link), |v| v.get_name().to_string()),
        plan.config
            .as_ref()
            .map_or("no config file".to_string(), |c| c.display().to_string()),
        plan.worker_threads
            .map_or(String::new(), |n| format!(", --worker-threads {n}")),
        if cfg!(feature = "shm") {
            ", built with Zenoh's shared memory"
        } else {
            ""
        }
    );
    // Every round has the default's window, or none has.
    let defaults: Option<Vec<f64>> = rounds.iter().map(|r| r.default_steps_per_s).collect();
    let speedups: Option<Vec<f64>> = rounds
        .iter()
        .map(|r| r.default_steps_per_s.map(|d| r.lockstep_steps_per_s / d))
        .collect();
    Ok(LockstepBench {
        setting,
        steps: rounds.iter().map(|r| r.steps).sum(),
        lockstep_steps_per_s: of(&|r| r.lockstep_steps_per_s),
        zenoh_roundtrips_per_s: of(&|r| r.zenoh_roundtrips_per_s),
        payload_bytes: payload.len(),
        ratio: of(&|r| r.ratio),
        default_steps_per_s: defaults.as_deref().map(median),
        speedup: speedups.as_deref().map(median),
        rounds,
    })
}

/// The plant's next clock status in `phase` (when it was heard, and its step), within
/// [`ANSWER_WITHIN`]; an error when the run finishes first. `after` names what was sent.
async fn next_status(
    node: &wmra_bus::Node,
    clock: &wmra_bus::Sub<wmra_proto::v1::ClockStatus>,
    phase: wmra_proto::v1::ClockPhase,
    after: &'static str,
) -> anyhow::Result<(std::time::Instant, u64)> {
    use wmra_proto::v1::ClockPhase;
    let wait = async {
        loop {
            let c = node.recv(clock).await?;
            if c.phase == phase as i32 {
                return anyhow::Ok((std::time::Instant::now(), c.step));
            }
            if c.phase == ClockPhase::Finished as i32 {
                anyhow::bail!(
                    "the plant finished the run ({}) while the benchmark waited for {phase:?} after {after}",
                    c.reason
                );
            }
        }
    };
    tokio::time::timeout(ANSWER_WITHIN, wait)
        .await
        .map_err(|_| {
            anyhow::anyhow!(
                "no {phase:?} status on {} within {} s after {after}",
                node.topics().clock(),
                ANSWER_WITHIN.as_secs()
            )
        })?
}

/// Send the plant a clock command.
async fn send_command(
    node: &wmra_bus::Node,
    control: &wmra_bus::Pub,
    command: wmra_proto::v1::ControlCommand,
) -> anyhow::Result<()> {
    let msg = wmra_proto::v1::ClockControl {
        header: Some(node.header()),
        command: command as i32,
    };
    Ok(control.put(&msg).await?)
}

/// One raw round trip: `payload` out on `bench/ping`, its echo back on `bench/pong`.
async fn round_trip(
    ping: &zenoh::pubsub::Publisher<'_>,
    pongs: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    payload: &[u8],
) -> anyhow::Result<()> {
    use anyhow::Context;
    ping.put(payload.to_vec())
        .await
        .map_err(|e| anyhow::anyhow!("put on {}: {e}", ping.key_expr()))?;
    tokio::time::timeout(std::time::Duration::from_secs(10), pongs.recv_async())
        .await
        .with_context(|| format!("no echo on {} within 10 s", pongs.key_expr()))?
        .map_err(|e| anyhow::anyhow!("{}: {e}", pongs.key_expr()))?;
    Ok(())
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
    /// Median steps per wall second writing the JSONL record and the MCAP file (`--mcap`).
    pub steps_per_s_recording_mcap: f64,
    /// `1 - steps_per_s_recording_mcap / steps_per_s_recording`: the share of the recording
    /// run's rate that MCAP writing costs.
    pub mcap_cost: f64,
    /// Bytes of one record.
    pub record_bytes: u64,
    /// Bytes of one MCAP file.
    pub mcap_bytes: u64,
}

/// Run the default goal fused `runs` times each without a record, with the JSONL record and
/// with the record and the MCAP file, the three kinds in turn.
pub fn fused(sim_seconds: f64, runs: u32) -> anyhow::Result<FusedBench> {
    use anyhow::Context;
    let dir = std::env::temp_dir().join(format!("wmra-bench-fused-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let record = dir.join("run.jsonl");
    let mcap = dir.join("run.mcap");
    let mut o = wmra_sim::embedded::RunOptions::new([0.20, 0.30, 0.25]);
    o.duration = Some(sim_seconds);
    let mut plain = Vec::new();
    let mut recording = Vec::new();
    let mut with_mcap = Vec::new();
    let mut steps = 0;
    for _ in 0..runs {
        o.record = None;
        o.mcap = None;
        let r = wmra_sim::fused::run(&o)?;
        steps = r.recorded_steps;
        plain.push(r.recorded_steps as f64 / r.wall_seconds);
        // The recording runs are timed until their files are synced (`fused::run` returns
        // then), the MCAP file's summary written.
        o.record = Some(record.clone());
        let started = std::time::Instant::now();
        let r = wmra_sim::fused::run(&o)?;
        recording.push(r.recorded_steps as f64 / started.elapsed().as_secs_f64());
        o.mcap = Some(mcap.clone());
        let started = std::time::Instant::now();
        let r = wmra_sim::fused::run(&o)?;
        with_mcap.push(r.recorded_steps as f64 / started.elapsed().as_secs_f64());
    }
    let size = |p: &std::path::Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let (record_bytes, mcap_bytes) = (size(&record), size(&mcap));
    let _ = std::fs::remove_dir_all(&dir);
    let (rec, rec_mcap) = (median(&recording), median(&with_mcap));
    Ok(FusedBench {
        steps,
        steps_per_s: median(&plain),
        steps_per_s_recording: rec,
        steps_per_s_recording_mcap: rec_mcap,
        mcap_cost: 1.0 - rec_mcap / rec,
        record_bytes,
        mcap_bytes,
    })
}
