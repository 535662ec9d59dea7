//! `wmra chaos FILE.toml`: the run of `wmra run` as four separate processes (planner, dynamics,
//! bridge, plant on a loopback mesh, [`crate::procs`]) under a fault script
//! ([`wmra_plant::faults`]): the plant injects its drops and delays itself (`--faults`), this
//! driver kills and restarts services (SIGKILL; the plant resumes from its checkpoint, the
//! planner from its `--history-dir`, the bridge appends to its record), pauses them
//! (SIGSTOP / SIGCONT) and publishes corrupt payloads, each when the run's `JointState` of its
//! step goes by, and says so with a `fault_injected` Event. In lockstep the record is the one
//! an undisturbed run writes; the same file gives the same faults at the same steps.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use wmra_bus::{EventSpec, Liveness, Node};
use wmra_plant::faults::{Fault, FaultScript, Kind};
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

use crate::procs::{Mesh, Proc};

/// `wmra chaos`.
#[derive(Debug, Clone, clap::Args)]
pub struct ChaosArgs {
    /// The fault script (TOML: `seed` and `[[fault]]` entries; see `wmra_plant::faults`).
    pub faults: PathBuf,
    /// The JSONL record the bridge writes.
    #[arg(long, value_name = "FILE.jsonl")]
    pub record: PathBuf,
    /// Tool goal X,Y,Z in metres.
    #[arg(long, value_name = "X,Y,Z", value_parser = wmra_sim::parse_xyz, default_value = "0.2,0.3,0.25")]
    pub goal: [f64; 3],
    /// Motion duration, seconds (default: the planner's shortest).
    #[arg(long, value_name = "SECONDS", value_parser = wmra_sim::goal_duration)]
    pub duration: Option<f64>,
    /// Plant parameters (TOML) for the plant process (e.g. a short `peer_timeout`).
    #[arg(long, value_name = "FILE.toml")]
    pub plant_params: Option<PathBuf>,
    /// Working folder: logs, the plant's checkpoints, the planner's history (default: a new
    /// folder in the temporary directory).
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Give up after this many wall-clock seconds, (0, one year].
    #[arg(long, default_value_t = 600.0, value_name = "SECONDS", value_parser = wmra_sim::seconds)]
    pub timeout: f64,
}

/// What a chaos run did.
#[derive(Debug, Clone)]
pub struct ChaosReport {
    /// The plant's FINISHED status.
    pub finished: v1::ClockStatus,
    /// The faults the driver injected, in order.
    pub injected: Vec<Fault>,
    /// Driver faults whose step the run never reached.
    pub not_reached: Vec<Fault>,
    /// The working folder.
    pub dir: PathBuf,
    /// Every `fault_injected` Event heard on the bus (plant's and driver's): `(step, message)`,
    /// sorted, a fault replayed by a resumed plant counted once.
    pub events: Vec<(u64, String)>,
}

struct Services {
    procs: Vec<Proc>,
    lines: Vec<(&'static str, Vec<String>)>,
}

fn member(service: &str) -> anyhow::Result<usize> {
    Ok(match service {
        "planner" => 0,
        "dynamics" => 1,
        "bridge" => 2,
        "plant" => 3,
        other => bail!("no service {other:?} in a chaos run"),
    })
}

fn topic_key(topics: &Topics, topic: &str) -> anyhow::Result<String> {
    Ok(topics.named(topic)?)
}

fn signal(p: &Proc, sig: &str) -> anyhow::Result<()> {
    let pid = p.child.id().to_string();
    let st = std::process::Command::new("kill")
        .args([sig, &pid])
        .status()
        .with_context(|| format!("kill {sig} {pid} (`wmra {}`)", p.name))?;
    if !st.success() {
        bail!("kill {sig} {pid} (`wmra {}`) failed: {st}", p.name);
    }
    Ok(())
}

/// Run the chaos script with the `wmra` executable `exe`.
pub async fn run(args: &ChaosArgs, exe: &Path) -> anyhow::Result<ChaosReport> {
    let script = FaultScript::load(&args.faults)?;
    let timeout = Duration::try_from_secs_f64(args.timeout)
        .with_context(|| format!("--timeout {}", args.timeout))?;
    let dir = match &args.dir {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("wmra-chaos-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("--dir {}", dir.display()))?;
    let run_id = format!("chaos-{}", std::process::id());
    let mesh = Mesh::new(exe, &run_id, 6).context("allocating loopback ports")?;
    let topics = Topics::new(&run_id).map_err(|e| anyhow::anyhow!("{e}"))?;
    let s = |p: &Path| p.display().to_string();
    let mut plant = vec![
        "--start".to_string(),
        "on-goal".into(),
        "--stop-at-rest".into(),
        "--wait-for".into(),
        "bridge".into(),
        "--resume".into(),
        s(&dir.join("checkpoints")),
        "--faults".into(),
        s(&args.faults),
    ];
    if let Some(p) = &args.plant_params {
        plant.extend(["--params".to_string(), s(p)]);
    }
    let lines: Vec<(&'static str, Vec<String>)> = vec![
        (
            "planner",
            vec!["--history-dir".into(), s(&dir.join("plans"))],
        ),
        ("dynamics", Vec::new()),
        (
            "bridge",
            vec!["--record".into(), s(&args.record), "--append".into()],
        ),
        ("plant", plant),
    ];
    // A fresh record: the bridge appends only to what this run wrote.
    match std::fs::remove_file(&args.record) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("--record {}", args.record.display())),
    }
    let _ = std::fs::remove_dir_all(dir.join("checkpoints"));
    let _ = std::fs::remove_dir_all(dir.join("plans"));

    let session = mesh.args(5).open().await?;
    let result = drive(
        args, timeout, &script, &mesh, &topics, &session, lines, &dir,
    )
    .await;
    let _ = session.close().await;
    result.map(|(finished, injected, not_reached, events)| ChaosReport {
        finished,
        injected,
        not_reached,
        dir,
        events,
    })
}

type Driven = (v1::ClockStatus, Vec<Fault>, Vec<Fault>, Vec<(u64, String)>);

#[allow(clippy::too_many_arguments)]
async fn drive(
    args: &ChaosArgs,
    timeout: Duration,
    script: &FaultScript,
    mesh: &Mesh,
    topics: &Topics,
    session: &zenoh::Session,
    lines: Vec<(&'static str, Vec<String>)>,
    dir: &Path,
) -> anyhow::Result<Driven> {
    let b = Node::join(session, topics.clone(), service::CLI, "chaos").await?;
    let states = b.subscriber::<v1::JointState>(topics.state()).await?;
    let clock = b.subscriber::<v1::ClockStatus>(topics.clock()).await?;
    let events = b.subscriber::<v1::Event>(topics.event()).await?;
    let node = b.announce().await?;
    let mut heard = std::collections::BTreeSet::new();
    let goal_pub = node.publisher(topics.goal()).await?;
    let mut svc = Services {
        procs: Vec::new(),
        lines,
    };
    for (i, (name, extra)) in svc.lines.iter().enumerate() {
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        svc.procs.push(
            mesh.spawn(i, &[name], &extra, Some(dir))
                .with_context(|| format!("starting `wmra {name}`"))?,
        );
    }
    for (key, what) in [
        (topics.alive(service::PLANNER, "default"), "the planner"),
        (topics.alive_any(service::PLANT), "the plant"),
    ] {
        let mut live = Liveness::watch(session, key.clone()).await?;
        if !live.wait_any(Duration::from_secs(60)).await? {
            bail!(
                "{what} did not come up within 60 s (liveliness {key}); logs in {}",
                dir.display()
            );
        }
    }
    let mut opts = wmra_sim::embedded::RunOptions::new(args.goal);
    opts.duration = args.duration;
    let mut goal = wmra_sim::embedded::run_goal(&opts);
    goal.header = Some(node.header());
    goal_pub.put(&goal).await?;

    let mut todo: std::collections::VecDeque<Fault> = script.driver_side().into();
    let mut injected = Vec::new();
    let mut seen = 0u64;
    // Paused services and when they resume: a pause never blocks this loop (the plant does not
    // wait for a paused bridge, and a fault due meanwhile is still injected at its step).
    let mut paused = Paused::default();
    let deadline = tokio::time::Instant::now() + timeout;
    let finished = loop {
        while todo.front().is_some_and(|f| f.step <= seen) {
            let Some(f) = todo.pop_front() else { break };
            let mut ev = EventSpec::warn("fault_injected", f.describe());
            ev.step = Some(f.step);
            node.event(ev).await;
            inject(&f, &mut svc, &mut paused, mesh, topics, &node, dir).await?;
            injected.push(f);
        }
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => bail!(
                "the chaos run did not finish within --timeout {} s (last step seen {seen}); logs in {}",
                args.timeout, dir.display()
            ),
            _ = tokio::time::sleep_until(paused.next()), if !paused.0.is_empty() => {
                paused.resume_due(&svc)?;
            }
            s = states.recv_raw() => {
                if let Ok(s) = s? {
                    seen = seen.max(s.step);
                    if node.epoch() == 0 {
                        node.set_epoch(wmra_proto::epoch_of(&s));
                    }
                }
            }
            e = events.recv_raw() => {
                if let Ok(e) = e? {
                    if e.code == "fault_injected" {
                        heard.insert((e.step.unwrap_or(0), e.message));
                    }
                }
            }
            c = clock.recv_raw() => {
                if let Ok(c) = c? {
                    if c.phase == v1::ClockPhase::Finished as i32 {
                        break c;
                    }
                }
            }
        }
    };
    paused.resume_all(&svc)?;
    // The bridge and the plant end by themselves once the record is complete.
    for i in [2, 3] {
        let p = &mut svc.procs[i];
        let st = p.wait_exit(Duration::from_secs(60)).await?;
        if !st.success() {
            bail!(
                "`wmra {}` exited with {st}; logs in {}",
                p.name,
                dir.display()
            );
        }
    }
    for p in &mut svc.procs {
        p.stop(Duration::from_secs(10)).await?;
    }
    while let Some(Ok(e)) = events.try_recv_raw() {
        if e.code == "fault_injected" {
            heard.insert((e.step.unwrap_or(0), e.message));
        }
    }
    Ok((
        finished,
        injected,
        todo.into_iter().collect(),
        heard.into_iter().collect(),
    ))
}

/// Paused services: `(when it resumes, index in Services)`.
#[derive(Default)]
struct Paused(Vec<(tokio::time::Instant, usize)>);

impl Paused {
    /// The earliest resume time (only polled when some service is paused).
    fn next(&self) -> tokio::time::Instant {
        self.0
            .iter()
            .map(|(t, _)| *t)
            .min()
            .unwrap_or_else(tokio::time::Instant::now)
    }

    /// SIGCONT every service whose pause is over.
    fn resume_due(&mut self, svc: &Services) -> anyhow::Result<()> {
        let now = tokio::time::Instant::now();
        let (due, rest): (Vec<_>, Vec<_>) = self.0.drain(..).partition(|(t, _)| *t <= now);
        self.0 = rest;
        for (_, i) in due {
            signal(&svc.procs[i], "-CONT")?;
        }
        Ok(())
    }

    /// SIGCONT service `i` now if it is paused (before it is killed or at the end).
    fn resume(&mut self, svc: &Services, i: usize) -> anyhow::Result<()> {
        if self.0.iter().any(|(_, j)| *j == i) {
            self.0.retain(|(_, j)| *j != i);
            signal(&svc.procs[i], "-CONT")?;
        }
        Ok(())
    }

    fn resume_all(&mut self, svc: &Services) -> anyhow::Result<()> {
        for (_, i) in std::mem::take(&mut self.0) {
            signal(&svc.procs[i], "-CONT")?;
        }
        Ok(())
    }
}

async fn inject(
    f: &Fault,
    svc: &mut Services,
    paused: &mut Paused,
    mesh: &Mesh,
    topics: &Topics,
    node: &Node,
    dir: &Path,
) -> anyhow::Result<()> {
    match &f.kind {
        Kind::Corrupt { topic, bytes } => {
            let p = node.publisher(topic_key(topics, topic)?).await?;
            p.put_bytes(bytes.clone()).await?;
        }
        Kind::Kill { service, down_ms } => {
            let i = member(service)?;
            // A paused process is resumed first: it then stops as any other.
            paused.resume(svc, i)?;
            svc.procs[i].stop(Duration::from_secs(10)).await?;
            tokio::time::sleep(Duration::from_millis(*down_ms)).await;
            let (name, extra) = &svc.lines[i];
            let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
            svc.procs[i] = mesh
                .spawn(i, &[name], &extra, Some(dir))
                .with_context(|| format!("restarting `wmra {name}`"))?;
        }
        Kind::Pause { service, ms } => {
            let i = member(service)?;
            paused.resume(svc, i)?;
            signal(&svc.procs[i], "-STOP")?;
            paused
                .0
                .push((tokio::time::Instant::now() + Duration::from_millis(*ms), i));
        }
        // The plant's own.
        Kind::DropState | Kind::DropTorque | Kind::DelayState(_) | Kind::DelayTorque(_) => {}
    }
    Ok(())
}
