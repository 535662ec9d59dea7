//! `wmra run`: all four services in one process over Zenoh, moving the arm from the home pose
//! to one goal and back to rest. By default they share one Zenoh session (a peer on a loopback
//! port, multicast scouting off): every message is still encoded, put, delivered and checked,
//! but from publisher to subscriber without a socket. `--sessions mesh` gives each its own
//! session, peers on loopback tcp (explicit endpoints), the network path of separate processes.
//! The records are byte-identical.
//!
//! The services are exactly the ones that run as separate processes; only the wiring (ports,
//! sessions, runtimes, shutdown) lives here. The plant itself waits for the bridge's token (as
//! `wmra plant --wait-for bridge` does), so the record holds every step from 0; a record that
//! does not is an error. When the run fails early, the services already started are shut down
//! and their tasks ended ([`Services`], a drop guard).

use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use tokio::sync::{mpsc, watch};
use wmra_bus::{free_local_ports, tcp_local, EventSpec, Liveness, Node, ZenohArgs};
use wmra_model::chain::Chain;
use wmra_model::Vector3;
use wmra_proto::topics::{service, Topics};
use wmra_proto::v1;

/// What `wmra run` does.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Tool target, frame 0, m.
    pub goal: [f64; 3],
    /// Motion duration, s (None: the planner picks it from the velocity limits).
    pub duration: Option<f64>,
    /// Tool via points before the target, m.
    pub via: Vec<[f64; 3]>,
    /// Goal options (limits, track policy, path kind). With `ignore_limits` the plant runs
    /// without end stops too ([`Chain::without_limits`]).
    pub goal_options: v1::GoalOptions,
    /// The model: the paper's arm on its straight track, or the chain of a model file with a
    /// `[track]` and a `[rail]` (`--model`).
    pub model: Chain,
    /// Plant parameters (`start` and `stop_at_rest` are set by the run).
    pub plant: wmra_plant::Params,
    /// Planner parameters.
    pub planner: wmra_planner::Params,
    /// Dynamics parameters.
    pub dynamics: wmra_dynamics::Params,
    /// Bridge parameters.
    pub bridge: wmra_bridge::Params,
    /// JSON-lines record of every plant step.
    pub record: Option<PathBuf>,
    /// The same lines as MCAP, written as the run goes (`wmra_bridge::mcap`).
    pub mcap: Option<PathBuf>,
    /// Rerun sink of the bridge.
    pub rerun: wmra_bridge::RerunSink,
    /// Run id (key namespace).
    pub run_id: String,
    /// Wall-clock bound on the whole run.
    pub timeout: Duration,
    /// Driver-side faults of a `--faults` script (corrupt payloads, by step); the plant's own
    /// are in `plant.faults`.
    pub faults: Vec<wmra_plant::faults::Fault>,
    /// One Zenoh session for all services, or one each on a loopback mesh.
    pub sessions: Sessions,
}

/// How the services of an embedded run reach one another over Zenoh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Sessions {
    /// One session shared by all services: Zenoh hands each sample to the local subscribers
    /// directly (still encoded, still checked), no socket in between. Several times faster.
    #[default]
    Shared,
    /// A session per service, peers on loopback tcp (the network path of a multi-process run).
    Mesh,
}

impl RunOptions {
    /// Defaults for a goal.
    pub fn new(goal: [f64; 3]) -> Self {
        Self {
            goal,
            duration: None,
            via: Vec::new(),
            goal_options: v1::GoalOptions::default(),
            model: Chain::default(),
            plant: wmra_plant::Params::default(),
            planner: wmra_planner::Params::default(),
            dynamics: wmra_dynamics::Params::default(),
            bridge: wmra_bridge::Params::default(),
            record: None,
            mcap: None,
            rerun: wmra_bridge::RerunSink::None,
            run_id: "embedded".to_string(),
            timeout: Duration::from_secs(600),
            faults: Vec::new(),
            sessions: Sessions::default(),
        }
    }
}

/// How a run went.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The plant's outcome.
    pub outcome: wmra_plant::Outcome,
    /// Final tool position, m.
    pub tool: Vector3<f64>,
    /// Distance from the final tool position to the goal, m.
    pub tool_error: f64,
    /// Wall time of the stepping, s.
    pub wall_seconds: f64,
    /// Lines the bridge recorded.
    pub recorded_steps: u64,
    /// Why the goal ended rejected (the planner's reason, or the contract's), when it did.
    pub rejection: Option<String>,
}

type ServiceTask = tokio::task::JoinHandle<anyhow::Result<()>>;

/// The runtime of the plant and the dynamics service (see [`Services`]).
pub const CONTROL: &str = "control";
/// The planner's runtime.
pub const PLANNER: &str = "planner";
/// The bridge's runtime.
pub const BRIDGE: &str = "bridge";

/// The services of one run: fired and aborted when dropped (a run that fails early leaves
/// nothing behind).
///
/// On a shared session the services run on Tokio runtimes of their own, one worker thread
/// each: the plant and the dynamics service together on [`CONTROL`] (the lockstep hands a step
/// from one to the other without a thread switch), the planner and the bridge each on its own.
/// There Zenoh delivers a sample to the local subscribers' queues in the publisher's thread,
/// and a full queue holds that thread until the subscriber drains it. So a subscriber that may
/// fall behind (the bridge, writing the record and the Rerun stream) must not share a worker
/// with a publisher it listens to, or its task could wait behind the blocked publisher (Tokio
/// does not steal a worker's LIFO slot) and the run would hang; apart, a full queue holds only
/// its publisher, as a congested link does between processes. The plant and the dynamics
/// service cannot fill each other's queue: in lockstep one message is in flight, and a
/// real-time plant yields at its step timer at least every Tokio budget (128 polls), far below
/// the queue depth (4096).
#[derive(Debug)]
pub struct Services {
    shutdown: Shutdown,
    tasks: Vec<(&'static str, ServiceTask)>,
    /// Each watched service's error as it ends with one ([`Services::spawn_watched`]).
    failed_tx: mpsc::UnboundedSender<(&'static str, String)>,
    failed_rx: mpsc::UnboundedReceiver<(&'static str, String)>,
    runtimes: Vec<(&'static str, tokio::runtime::Runtime)>,
    /// Whether [`Services::spawn`] starts the runtimes (a shared session), or spawns on the
    /// caller's (a mesh: Zenoh's own threads deliver, a full queue holds one of them).
    own_runtimes: bool,
}

impl Services {
    /// No services yet; `own_runtimes` as [`Services::spawn`] says.
    pub fn new(own_runtimes: bool) -> Self {
        let (failed_tx, failed_rx) = mpsc::unbounded_channel();
        Self {
            shutdown: Shutdown::new(),
            tasks: Vec::new(),
            failed_tx,
            failed_rx,
            runtimes: Vec::new(),
            own_runtimes,
        }
    }

    /// Run `fut` on the runtime named `runtime` (started at its first use, one worker
    /// thread), or on the caller's runtime without `own_runtimes`.
    pub fn spawn<T: Send + 'static>(
        &mut self,
        runtime: &'static str,
        fut: impl Future<Output = T> + Send + 'static,
    ) -> anyhow::Result<tokio::task::JoinHandle<T>> {
        if !self.own_runtimes {
            return Ok(tokio::spawn(fut));
        }
        if let Some((_, rt)) = self.runtimes.iter().find(|(name, _)| *name == runtime) {
            return Ok(rt.spawn(fut));
        }
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name(format!("wmra-{runtime}"))
            .enable_all()
            .build()
            .with_context(|| format!("starting the {runtime} runtime"))?;
        let h = rt.spawn(fut);
        self.runtimes.push((runtime, rt));
        Ok(h)
    }

    /// [`Services::spawn`] of the service `name`, whose error (if it ends with one) also
    /// reaches [`Services::unless_failed`] at once.
    pub fn spawn_watched<T: Send + 'static>(
        &mut self,
        name: &'static str,
        runtime: &'static str,
        fut: impl Future<Output = anyhow::Result<T>> + Send + 'static,
    ) -> anyhow::Result<tokio::task::JoinHandle<anyhow::Result<T>>> {
        let tx = self.failed_tx.clone();
        self.spawn(runtime, async move {
            let r = fut.await;
            if let Err(e) = &r {
                let _ = tx.send((name, format!("{e:#}")));
            }
            r
        })
    }

    /// `fut`, or the first watched service's error if one ends with an error before `fut`
    /// is ready: a run whose service has failed stops at once with that service's own error.
    pub async fn unless_failed<T>(
        &mut self,
        fut: impl Future<Output = anyhow::Result<T>>,
    ) -> anyhow::Result<T> {
        tokio::select! {
            r = fut => r,
            Some((name, e)) = self.failed_rx.recv() => Err(anyhow::anyhow!("the {name} failed: {e}")),
        }
    }

    /// Stop them: fire the shutdown and wait (at most `timeout` each) for the tasks.
    pub async fn stop(mut self, timeout: Duration) -> anyhow::Result<()> {
        self.shutdown.fire();
        for (name, task) in std::mem::take(&mut self.tasks) {
            match tokio::time::timeout(timeout, task).await {
                Ok(joined) => joined.with_context(|| format!("{name} task"))??,
                Err(_) => tracing::warn!(
                    "{name} did not stop within {} s of the shutdown",
                    timeout.as_secs_f64()
                ),
            }
        }
        Ok(())
    }
}

impl Drop for Services {
    fn drop(&mut self) {
        self.shutdown.fire();
        for (_, t) in &self.tasks {
            t.abort();
        }
        // Dropping a runtime blocks, which an async context forbids: let its thread go.
        for (_, rt) in std::mem::take(&mut self.runtimes) {
            rt.shutdown_background();
        }
    }
}

/// A shutdown signal shared by the services of one run.
#[derive(Debug, Clone)]
pub struct Shutdown {
    tx: watch::Sender<bool>,
}

impl Default for Shutdown {
    fn default() -> Self {
        Self::new()
    }
}

impl Shutdown {
    /// Not yet fired.
    pub fn new() -> Self {
        Self {
            tx: watch::channel(false).0,
        }
    }
    /// A future that resolves once [`Shutdown::fire`] was called.
    pub fn signal(&self) -> impl Future<Output = ()> + Send + 'static {
        let mut rx = self.tx.subscribe();
        async move {
            let _ = rx.wait_for(|fired| *fired).await;
        }
    }
    /// Fire.
    pub fn fire(&self) {
        self.tx.send_replace(true);
    }
}

/// Open `n` peer sessions on loopback forming a full mesh: session i listens on its own port
/// and connects to every earlier one.
pub async fn loopback_mesh(run: &str, n: usize) -> anyhow::Result<Vec<zenoh::Session>> {
    // A port found free may be taken by another program before the session binds it: then
    // try again with other ports (a bounded number of times).
    const ATTEMPTS: usize = 5;
    let mut last = None;
    for _ in 0..ATTEMPTS {
        match open_mesh(run, n).await {
            Ok(s) => return Ok(s),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| anyhow::anyhow!("no attempt made")))
        .with_context(|| format!("opening {n} loopback sessions ({ATTEMPTS} attempts)"))
}

async fn open_mesh(run: &str, n: usize) -> anyhow::Result<Vec<zenoh::Session>> {
    let ports = free_local_ports(n).context("allocating loopback ports")?;
    let mut sessions: Vec<zenoh::Session> = Vec::with_capacity(n);
    for i in 0..n {
        let args = ZenohArgs::loopback(
            run,
            vec![tcp_local(ports[i])],
            ports[..i].iter().map(|p| tcp_local(*p)).collect(),
        );
        match args.open().await {
            Ok(s) => sessions.push(s),
            Err(e) => {
                for s in sessions {
                    let _ = s.close().await;
                }
                return Err(anyhow::Error::new(e).context(format!("opening session {i}")));
            }
        }
    }
    Ok(sessions)
}

/// The one session of a shared run: a peer listening on a free loopback port (so that a tool
/// may still connect to it), multicast scouting off.
async fn one_session(run: &str) -> anyhow::Result<zenoh::Session> {
    loopback_mesh(run, 1)
        .await?
        .pop()
        .context("opening the run's session")
}

async fn wait_alive(session: &zenoh::Session, key: String, what: &str) -> anyhow::Result<()> {
    let mut live = Liveness::watch(session, key.clone()).await?;
    if !live.wait_any(Duration::from_secs(30)).await? {
        bail!("{what} did not come up within 30 s (liveliness {key})");
    }
    Ok(())
}

/// Run all services in this process and move to the goal.
pub async fn run(opts: RunOptions) -> anyhow::Result<RunReport> {
    let topics = Topics::new(&opts.run_id).map_err(|e| anyhow::anyhow!("--run: {e}"))?;
    if opts.sessions == Sessions::Shared {
        let s = one_session(&opts.run_id).await?;
        let result = run_on(&opts, &topics, [&s, &s, &s, &s, &s]).await;
        let _ = s.close().await;
        return result;
    }
    let sessions = loopback_mesh(&opts.run_id, 5).await?;
    let [plant_s, dyn_s, plan_s, bridge_s, cli_s]: [zenoh::Session; 5] = sessions
        .try_into()
        .map_err(|_| anyhow::anyhow!("expected 5 sessions"))?;
    let result = run_on(
        &opts,
        &topics,
        [&plant_s, &dyn_s, &plan_s, &bridge_s, &cli_s],
    )
    .await;
    for s in [plant_s, dyn_s, plan_s, bridge_s, cli_s] {
        let _ = s.close().await;
    }
    result
}

async fn run_on(
    opts: &RunOptions,
    topics: &Topics,
    [plant_s, dyn_s, plan_s, bridge_s, cli_s]: [&zenoh::Session; 5],
) -> anyhow::Result<RunReport> {
    let mut services = Services::new(opts.sessions == Sessions::Shared);

    // The client side: a node to publish the goal.
    let cli = Node::join(cli_s, topics.clone(), service::CLI, "run")
        .await?
        .announce()
        .await?;
    let goal_pub = cli.publisher(topics.goal()).await?;

    {
        let cfg = wmra_planner::Config {
            topics: topics.clone(),
            instance: "default".to_string(),
            model: opts.model.clone(),
            params: opts.planner.clone(),
        };
        let sig = services.shutdown.signal();
        let s = plan_s.clone();
        let h = services.spawn_watched("planner", PLANNER, async move {
            wmra_planner::run(&s, cfg, sig).await
        })?;
        services.tasks.push(("planner", h));
    }
    {
        let cfg = wmra_dynamics::Config {
            topics: topics.clone(),
            instance: "main".to_string(),
            model: opts.model.clone(),
            params: opts.dynamics.clone(),
        };
        let sig = services.shutdown.signal();
        let s = dyn_s.clone();
        let h = services.spawn_watched("dynamics service", CONTROL, async move {
            wmra_dynamics::run(&s, cfg, sig).await
        })?;
        services.tasks.push(("dynamics", h));
    }
    let bridge = {
        let rec = wmra_bridge::open_rerun_async(&opts.rerun, "wmra").await?;
        let cfg = wmra_bridge::Config {
            topics: topics.clone(),
            instance: "main".to_string(),
            model: opts.model.clone(),
            params: opts.bridge.clone(),
            record: opts.record.clone(),
            mcap: opts.mcap.clone(),
            rerun: opts.rerun.clone(),
        };
        let sig = services.shutdown.signal();
        let s = bridge_s.clone();
        AbortOnDrop::new(services.spawn_watched("bridge", BRIDGE, async move {
            wmra_bridge::run(&s, cfg, rec, sig).await
        })?)
    };
    services
        .unless_failed(wait_alive(
            cli_s,
            topics.alive(service::PLANNER, "default"),
            "the planner",
        ))
        .await?;
    services
        .unless_failed(wait_alive(
            cli_s,
            topics.alive_any(service::DYNAMICS),
            "the dynamics service",
        ))
        .await?;

    let mut plant_params = opts.plant_params();
    // The plant waits for the recorder on its own session: it then has the bridge's
    // subscriptions before it publishes step 0.
    if !plant_params.wait_for.iter().any(|w| w == service::BRIDGE) {
        plant_params.wait_for.push(service::BRIDGE.to_string());
    }
    let plant = {
        let cfg = wmra_plant::Config {
            topics: topics.clone(),
            instance: "main".to_string(),
            model: opts.plant_model(),
            params: plant_params,
        };
        let sig = services.shutdown.signal();
        let s = plant_s.clone();
        AbortOnDrop::new(services.spawn_watched("plant", CONTROL, async move {
            wmra_plant::run(&s, cfg, sig).await
        })?)
    };
    services
        .unless_failed(wait_alive(
            cli_s,
            topics.alive_any(service::PLANT),
            "the plant",
        ))
        .await?;

    let corrupter = if opts.faults.is_empty() {
        None
    } else {
        let states = wmra_bus::subscribe::<v1::JointState>(cli_s, topics.state()).await?;
        let mut pubs = Vec::new();
        for f in &opts.faults {
            if let wmra_plant::faults::Kind::Corrupt { topic, bytes } = &f.kind {
                let key = topics.named(topic)?;
                pubs.push((f.clone(), cli.publisher(key).await?, bytes.clone()));
            }
        }
        let node = Node::join(cli_s, topics.clone(), service::CLI, "faults")
            .await?
            .announce()
            .await?;
        Some(AbortOnDrop::new(tokio::spawn(async move {
            // Each corrupt payload when the state of its step goes by, with its Event.
            let mut seen = 0u64;
            for (f, p, bytes) in pubs {
                while seen < f.step {
                    match states.recv_raw().await {
                        Ok(Ok(s)) => {
                            seen = seen.max(s.step);
                            node.set_epoch(wmra_proto::epoch_of(&s));
                        }
                        Ok(Err(_)) => {}
                        Err(_) => return,
                    }
                }
                let mut ev = EventSpec::warn("fault_injected", f.describe());
                ev.step = Some(f.step);
                node.event(ev).await;
                let _ = p.put_bytes(bytes).await;
            }
        })))
    };
    let mut goal = run_goal(opts);
    goal.header = Some(cli.header());
    goal_pub.put(&goal).await?;
    let started = Instant::now();

    let outcome = match tokio::time::timeout(
        opts.timeout,
        services.unless_failed(async { plant.join().await.context("plant task")? }),
    )
    .await
    {
        Ok(joined) => joined?,
        Err(_) => {
            cli.event(EventSpec::error(
                "run_timeout",
                format!(
                    "the run did not finish within {} s",
                    opts.timeout.as_secs_f64()
                ),
            ))
            .await;
            bail!(
                "the run did not finish within --timeout {} s",
                opts.timeout.as_secs_f64()
            );
        }
    };
    let wall_seconds = started.elapsed().as_secs_f64();
    drop(corrupter);
    // The bridge ends by itself once it has written through the FINISHED step.
    let summary = tokio::time::timeout(Duration::from_secs(60), bridge.join())
        .await
        .context("the bridge did not finish writing the record within 60 s of the end of the run")?
        .context("bridge task")??;
    services.stop(Duration::from_secs(10)).await?;
    drop(cli);
    if let Some(why) = &summary.incomplete {
        bail!("{why}");
    }
    let tool = opts.model.tool_position(&outcome.final_state.q);
    let tool_error = (tool - Vector3::from(opts.goal)).norm();
    let rejection = outcome
        .rejection
        .as_ref()
        .map(|(code, reason)| format!("{reason} ({code})"));
    Ok(RunReport {
        outcome,
        tool,
        tool_error,
        wall_seconds,
        recorded_steps: summary.steps_written,
        rejection,
    })
}

/// A task aborted when dropped before it was joined.
#[derive(Debug)]
struct AbortOnDrop<T>(Option<tokio::task::JoinHandle<T>>);

impl<T> AbortOnDrop<T> {
    fn new(h: tokio::task::JoinHandle<T>) -> Self {
        Self(Some(h))
    }
    async fn join(mut self) -> anyhow::Result<T> {
        match self.0.take() {
            Some(h) => Ok(h.await?),
            None => bail!("task already joined"),
        }
    }
}

impl<T> Drop for AbortOnDrop<T> {
    fn drop(&mut self) {
        if let Some(h) = &self.0 {
            h.abort();
        }
    }
}

impl RunOptions {
    /// The plant's parameters in a run of one goal: it starts on the goal and stops at rest.
    pub fn plant_params(&self) -> wmra_plant::Params {
        wmra_plant::Params {
            start: wmra_plant::StartParam::OnGoal,
            stop_at_rest: true,
            ..self.plant.clone()
        }
    }

    /// The model the plant integrates: `ignore_limits` reproduces the paper's arm, which has no
    /// stops, so the plant's end stops (the physical limits) go too, or they would hold the
    /// arm off a target beyond them.
    pub fn plant_model(&self) -> Chain {
        if self.goal_options.ignore_limits {
            self.model.without_limits()
        } else {
            self.model.clone()
        }
    }
}

/// The goal `wmra run` sends: id 1, at step 0, to the default planner.
pub fn run_goal(opts: &RunOptions) -> v1::Goal {
    v1::Goal {
        header: Some(wmra_proto::header("cli/run")),
        id: 1,
        target: Some(wmra_proto::check::to_vec3(opts.goal)),
        duration: opts.duration,
        planner: String::new(),
        options: Some(opts.goal_options),
        start_time: Some(0.0),
        via: opts
            .via
            .iter()
            .map(|v| wmra_proto::check::to_vec3(*v))
            .collect(),
    }
}
