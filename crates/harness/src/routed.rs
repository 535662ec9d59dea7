//! Runs over one Zenoh router: a router session opened in this process, and the four services
//! of a run as separate `wmra` processes in client mode connected to it, each run under its own
//! run id. Used by the storm and load tests and by `wmra bench soak` (several runs at once on
//! one router, a storm beside a run).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use wmra_bus::{Liveness, Node, Sub};
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

use crate::procs::{Mesh, Proc};

/// A Zenoh router in this process, listening on a loopback port.
#[derive(Debug)]
pub struct Router {
    /// Its session (mode router).
    pub session: zenoh::Session,
    /// The endpoint clients connect to.
    pub endpoint: String,
}

impl Router {
    /// Open a router on a free loopback port (retried on another port when one was taken).
    pub async fn open() -> anyhow::Result<Self> {
        let mut last = None;
        for _ in 0..5 {
            let port = wmra_bus::free_local_ports(1)?[0];
            let endpoint = wmra_bus::tcp_local(port);
            let mut args = wmra_bus::ZenohArgs::loopback("router", vec![endpoint.clone()], vec![]);
            args.mode = Some(wmra_bus::Mode::Router);
            match args.open().await {
                Ok(session) => return Ok(Self { session, endpoint }),
                Err(e) => last = Some(e),
            }
        }
        Err(anyhow::anyhow!(
            "opening a router on loopback (5 attempts): {last:?}"
        ))
    }

    /// Zenoh flags of a client of this router on run `run`.
    pub fn client_flags(&self, run: &str) -> Vec<String> {
        [
            "--run",
            run,
            "--mode",
            "client",
            "--no-multicast-scouting",
            "-e",
            &self.endpoint,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    }

    /// A client session of this router opened in this process.
    pub async fn client(&self, run: &str) -> anyhow::Result<zenoh::Session> {
        let mut args = wmra_bus::ZenohArgs::loopback(run, vec![], vec![self.endpoint.clone()]);
        args.mode = Some(wmra_bus::Mode::Client);
        Ok(args.open().await?)
    }
}

/// The four services of one run as processes, the bridge recording to `record`.
#[derive(Debug)]
pub struct Run {
    /// Run id.
    pub run: String,
    /// The record the bridge writes.
    pub record: PathBuf,
    /// The processes: planner, dynamics, bridge, plant.
    pub procs: Vec<Proc>,
}

/// Start planner, dynamics, bridge (`--record record`) and plant (one goal: starts on it,
/// stops at rest, waits for the bridge) of run `run` as clients of `router`, logging into
/// `log_dir`.
pub fn start(
    exe: &Path,
    router: &Router,
    run: &str,
    record: &Path,
    log_dir: &Path,
) -> anyhow::Result<Run> {
    let mut mesh = Mesh::new(exe, run, 0)?;
    mesh.rust_log = "info,zenoh=warn".into();
    let flags = router.client_flags(run);
    let rec = record.display().to_string();
    let spawn = |i: usize, sub: &str, extra: &[&str]| {
        mesh.spawn_with(i, &[sub], flags.clone(), extra, Some(log_dir))
            .with_context(|| format!("starting wmra {sub} of run {run}"))
    };
    let procs = vec![
        spawn(0, "planner", &[])?,
        spawn(1, "dynamics", &[])?,
        spawn(2, "bridge", &["--record", &rec])?,
        spawn(
            3,
            "plant",
            &[
                "--start",
                "on-goal",
                "--stop-at-rest",
                "--wait-for",
                "bridge",
            ],
        )?,
    ];
    Ok(Run {
        run: run.to_string(),
        record: record.to_path_buf(),
        procs,
    })
}

/// A client of one run: its Events and clock, and a goal publisher.
#[derive(Debug)]
pub struct Client {
    /// The node (`cli/<instance>`).
    pub node: Node,
    /// Events of the run.
    pub events: Sub<v1::Event>,
    /// Clock statuses of the run.
    pub clock: Sub<v1::ClockStatus>,
    goal: wmra_bus::Pub,
    /// The run's epoch, from the plant's first status ([`Client::wait_ready`]): statuses
    /// and Events of other epochs are not the run's.
    epoch: Option<u64>,
}

impl Client {
    /// Join run `topics` on `session` as `cli/<instance>`.
    pub async fn join(
        session: &zenoh::Session,
        topics: &Topics,
        instance: &str,
    ) -> anyhow::Result<Self> {
        let b = Node::join(session, topics.clone(), service::CLI, instance).await?;
        let events = b.subscriber(topics.event()).await?;
        let clock = b.subscriber(topics.clock()).await?;
        let node = b.announce().await?;
        let goal = node.publisher(topics.goal()).await?;
        Ok(Self {
            node,
            events,
            clock,
            goal,
            epoch: None,
        })
    }

    /// Wait until the plant says it waits for the first goal (every service is up), within
    /// `within`.
    pub async fn wait_ready(&mut self, within: Duration) -> anyhow::Result<()> {
        let topics = self.node.topics();
        let mut plant =
            Liveness::watch(self.node.session(), topics.alive_any(service::PLANT)).await?;
        if !plant.wait_any(within).await? {
            bail!(
                "no plant token on {} within {within:?}",
                topics.alive_any(service::PLANT)
            );
        }
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let c = tokio::time::timeout_at(deadline, self.clock.recv_raw())
                .await
                .with_context(|| {
                    format!(
                        "no ClockStatus 'waiting for the first goal' on {} within {within:?}",
                        topics.clock()
                    )
                })??;
            if let Ok(c) = c {
                let from_plant = c
                    .header
                    .as_ref()
                    .is_some_and(|h| h.source.starts_with("plant/"));
                if from_plant && c.reason == "waiting for the first goal" {
                    self.epoch = Some(wmra_proto::epoch_of(&c));
                    return Ok(());
                }
            }
        }
    }

    /// The run's epoch, once [`Client::wait_ready`] has seen it.
    pub fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// An Event of this run: of its epoch, or of epoch 0 (a service that has not seen the
    /// run's first state yet).
    fn ours(&self, e: &v1::Event) -> bool {
        let ep = wmra_proto::epoch_of(e);
        ep == 0 || self.epoch.is_none_or(|r| r == ep)
    }

    /// Send the run's goal: id 1, start_time 0 (admitted at step 0 however late it comes).
    pub async fn send_goal(&self, target: [f64; 3], duration: f64) -> anyhow::Result<()> {
        self.goal
            .put(&v1::Goal {
                header: Some(self.node.header()),
                id: 1,
                target: Some(wmra_proto::check::to_vec3(target)),
                duration: Some(duration),
                start_time: Some(0.0),
                ..Default::default()
            })
            .await?;
        Ok(())
    }
}

/// What a client saw of a run after its goal.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Seen {
    /// Wall seconds from the goal to its `goal_admitted` Event.
    pub admitted_after_s: f64,
    /// Wall seconds from the goal to `ClockStatus FINISHED`.
    pub finished_after_s: f64,
    /// The FINISHED step.
    pub finished_step: u64,
    /// Refusals the Events reported, per code, folded counts included.
    pub refusals: std::collections::BTreeMap<String, u64>,
}

/// Follow the run after its goal: the goal admitted within `admit_within`, the run FINISHED
/// with success within `finish_within`; refusal Events counted (with what each folded in)
/// meanwhile.
pub async fn follow(
    c: &Client,
    sent: Instant,
    admit_within: Duration,
    finish_within: Duration,
) -> anyhow::Result<Seen> {
    let mut seen = Seen::default();
    let mut admitted = None;
    let admit_by = tokio::time::Instant::from_std(sent) + admit_within;
    let finish_by = tokio::time::Instant::from_std(sent) + finish_within;
    loop {
        let by = if admitted.is_none() {
            admit_by
        } else {
            finish_by
        };
        tokio::select! {
            biased;
            s = c.clock.recv_raw() => {
                if let Ok(s) = s? {
                    if c.epoch.is_some_and(|e| e == wmra_proto::epoch_of(&s)) && s.phase == v1::ClockPhase::Finished as i32 {
                        if !s.success {
                            bail!("the run finished without success at step {}: {}", s.step, s.reason);
                        }
                        seen.finished_after_s = sent.elapsed().as_secs_f64();
                        seen.finished_step = s.step;
                        if admitted.is_none() {
                            bail!("the run finished but its goal's goal_admitted Event never came");
                        }
                        return Ok(seen);
                    }
                }
            }
            e = c.events.recv_raw() => {
                if let Ok(e) = e? {
                    if !c.ours(&e) {
                        continue;
                    }
                    if e.code == "goal_admitted" && e.goal_id == 1 && admitted.is_none() {
                        admitted = Some(sent.elapsed().as_secs_f64());
                        seen.admitted_after_s = sent.elapsed().as_secs_f64();
                    }
                    count_refusal(&e, &mut seen.refusals);
                }
            }
            () = tokio::time::sleep_until(by) => {
                if admitted.is_none() {
                    bail!(
                        "goal 1 was not admitted within {admit_within:?} of being sent (no goal_admitted Event on {})",
                        c.node.topics().event()
                    );
                }
                bail!("the run did not finish within {finish_within:?} of its goal");
            }
        }
    }
}

fn count_refusal(e: &v1::Event, into: &mut std::collections::BTreeMap<String, u64>) {
    if e.severity != v1::Severity::Info as i32 || e.code.ends_with("_ignored") {
        *into.entry(e.code.clone()).or_insert(0) += 1 + wmra_bus::folded_count(&e.message);
    }
}

/// Count the refusal Events that arrive within `window` (the counts services fold in and
/// publish a second later, or when they stop) into `into`.
pub async fn count_refusals(
    c: &Client,
    window: Duration,
    into: &mut std::collections::BTreeMap<String, u64>,
) -> anyhow::Result<()> {
    let until = tokio::time::Instant::now() + window;
    while let Ok(e) = tokio::time::timeout_at(until, c.events.recv_raw()).await {
        if let Ok(e) = e? {
            if c.ours(&e) {
                count_refusal(&e, into);
            }
        }
    }
    Ok(())
}

/// Wait for every process of `run` to exit by itself within `within` (the bridge exits once
/// its record is complete); the bridge must exit 0. The others are stopped then.
pub async fn finish(run: &mut Run, within: Duration) -> anyhow::Result<()> {
    let deadline = Instant::now() + within;
    let bridge = run
        .procs
        .iter_mut()
        .find(|p| p.name == "bridge")
        .context("no bridge process")?;
    let status = loop {
        if let Some(s) = bridge.child.try_wait()? {
            break s;
        }
        if Instant::now() > deadline {
            bail!(
                "the bridge of run {} had not exited {within:?} after the run finished",
                run.run
            );
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    if !status.success() {
        bail!("the bridge of run {} exited with {status}", run.run);
    }
    for p in run.procs.iter_mut() {
        p.stop(Duration::from_secs(10)).await?;
    }
    Ok(())
}
