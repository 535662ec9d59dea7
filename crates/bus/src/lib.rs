//! `wmra-bus`: the Zenoh plumbing every wmra service shares, so that services contain only
//! their own logic.
//!
//! - [`ZenohArgs`]: the one set of Zenoh flags (`--config`, `-e/--connect`, `-l/--listen`,
//!   `--mode`, `--no-multicast-scouting`, `--run`) flattened into every service's CLI, and
//!   its translation into a `zenoh::Config`.
//! - [`Node`]: one service instance on the bus: its liveliness token, typed publishers
//!   ([`Pub`]) and subscribers ([`Sub`]) that encode/decode prost messages, check the schema
//!   version, and turn every refused payload into an [`Event`](wmra_proto::v1::Event).
//! - [`Liveness`]: watches which instances of a service are alive.
//! - [`free_local_ports`]: loopback ports for the embedded single-process run and for tests.
//! - [`kit`]: the service kit — one params trait and error, one set of service flags, one
//!   `serve` main, one refusal Event.

mod events;
pub use events::{ROUTER_EVENT_HZ, SPACING as EVENT_SPACING};
pub mod kit;

pub use kit::{refused, serve, ParamsError, ServiceArgs, ServiceConfig, ServiceParams};

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use wmra_proto::topics::Topics;
use wmra_proto::v1;
use wmra_proto::{decode, Headed};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

/// Errors of the bus layer.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// A Zenoh call failed.
    #[error("zenoh: {context}: {message}")]
    Zenoh {
        /// What was being done.
        context: String,
        /// Zenoh's error text.
        message: String,
    },
    /// A flag or config value is invalid.
    #[error("{field}: {problem}")]
    Config {
        /// The flag or config key.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// A subscriber's channel closed (the session is shutting down).
    #[error("subscription to {key} closed")]
    Closed {
        /// The key expression.
        key: String,
    },
}

/// A Zenoh error with its context, which is built only when there is an error (`put` runs on
/// every message of the control path).
fn zerr(context: impl FnOnce() -> String) -> impl FnOnce(zenoh::Error) -> BusError {
    move |e| BusError::Zenoh {
        context: context(),
        message: e.to_string(),
    }
}

/// Zenoh session modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer (the default).
    Peer,
    /// Client of a router.
    Client,
    /// Router.
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// The Zenoh flags shared by every wmra command.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// A Zenoh configuration file (JSON5); the flags below override it.
    #[arg(long = "config", value_name = "FILE.json5")]
    pub config: Option<PathBuf>,
    /// Endpoints to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/127.0.0.1:7448 (repeatable).
    #[arg(short = 'l', long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Session mode.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Disable multicast scouting (use explicit endpoints only).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// Run id: every key is namespaced `wmra/<run>/...`.
    #[arg(long, default_value = wmra_proto::topics::DEFAULT_RUN, value_name = "ID")]
    pub run: String,
    /// In client mode (by `--mode` or the config file), how long to keep trying to reach the
    /// router before exiting with an error that names it, in seconds (0.1..=3600).
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_CONNECT_TIMEOUT_S)]
    pub connect_timeout: f64,
}

/// How long a client keeps trying to reach its router by default, in seconds.
pub const DEFAULT_CONNECT_TIMEOUT_S: f64 = 30.0;
/// The bounds of `--connect-timeout`, in seconds.
pub const CONNECT_TIMEOUT_RANGE_S: (f64, f64) = (0.1, 3600.0);

impl ZenohArgs {
    /// Arguments for a peer on loopback with explicit endpoints and multicast scouting off.
    pub fn loopback(run: &str, listen: Vec<String>, connect: Vec<String>) -> Self {
        Self {
            config: None,
            connect,
            listen,
            mode: Some(Mode::Peer),
            no_multicast_scouting: true,
            run: run.to_string(),
            connect_timeout: DEFAULT_CONNECT_TIMEOUT_S,
        }
    }

    /// The topics of the run these flags name.
    pub fn topics(&self) -> Result<Topics, BusError> {
        Topics::new(&self.run).map_err(|e| BusError::Config {
            field: "--run".into(),
            problem: e.to_string(),
        })
    }

    /// Build the Zenoh configuration.
    pub fn to_config(&self) -> Result<zenoh::Config, BusError> {
        let mut cfg = match &self.config {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| BusError::Config {
                field: "--config".into(),
                problem: format!("{}: {e}", path.display()),
            })?,
            None => zenoh::Config::default(),
        };
        let set = |cfg: &mut zenoh::Config, key: &str, value: String, field: &str| {
            cfg.insert_json5(key, &value).map_err(|e| BusError::Config {
                field: field.into(),
                problem: format!("{value}: {e}"),
            })
        };
        if let Some(mode) = self.mode {
            set(&mut cfg, "mode", format!("\"{}\"", mode.as_str()), "--mode")?;
        }
        for (field, key, list) in [
            ("--connect", "connect/endpoints", &self.connect),
            ("--listen", "listen/endpoints", &self.listen),
        ] {
            if !list.is_empty() {
                for ep in list {
                    validate_endpoint(field, ep)?;
                }
                let json = format!(
                    "[{}]",
                    list.iter()
                        .map(|e| format!("\"{e}\""))
                        .collect::<Vec<_>>()
                        .join(",")
                );
                set(&mut cfg, key, json, field)?;
            }
        }
        if self.no_multicast_scouting {
            set(
                &mut cfg,
                "scouting/multicast/enabled",
                "false".into(),
                "--no-multicast-scouting",
            )?;
        }
        if config_mode(&cfg) == "client" {
            // Zenoh's client default is one try (a client started before its router exits at
            // once); a wmra client keeps trying for --connect-timeout, then exits.
            let (lo, hi) = CONNECT_TIMEOUT_RANGE_S;
            if !(self.connect_timeout.is_finite() && (lo..=hi).contains(&self.connect_timeout)) {
                return Err(BusError::Config {
                    field: "--connect-timeout".into(),
                    problem: format!(
                        "{} s is out of range: must be {lo}..={hi} s",
                        self.connect_timeout
                    ),
                });
            }
            let ms = (self.connect_timeout * 1000.0).round() as u64;
            let field = "--connect-timeout";
            set(&mut cfg, "connect/timeout_ms", ms.to_string(), field)?;
            set(&mut cfg, "connect/exit_on_failure", "true".into(), field)?;
            set(
                &mut cfg,
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}".into(),
                field,
            )?;
        }
        Ok(cfg)
    }

    /// Open a session with these flags. A client that cannot reach its router within
    /// `--connect-timeout` gets an error naming the endpoints it tried.
    pub async fn open(&self) -> Result<Session, BusError> {
        let cfg = self.to_config()?;
        let mode = config_mode(&cfg);
        let endpoints = cfg
            .get_json("connect/endpoints")
            .unwrap_or_else(|_| "[]".into());
        zenoh::open(cfg).await.map_err(|e| {
            let context = if mode == "client" {
                format!(
                    "could not reach the router at {endpoints} within {} s (--connect-timeout; \
                     is `wmra router` running there, and is the address reachable?)",
                    self.connect_timeout
                )
            } else {
                format!("open a {mode} session (connect {endpoints})")
            };
            BusError::Zenoh {
                context,
                message: e.to_string(),
            }
        })
    }
}

/// The session mode a configuration names (`peer` when it names none).
fn config_mode(cfg: &zenoh::Config) -> String {
    cfg.get_json("mode")
        .ok()
        .map(|m| m.trim_matches('"').to_string())
        .filter(|m| !m.is_empty() && m != "null")
        .unwrap_or_else(|| "peer".into())
}

fn validate_endpoint(field: &str, ep: &str) -> Result<(), BusError> {
    let ok = ep.split_once('/').is_some_and(|(proto, addr)| {
        !proto.is_empty() && !addr.is_empty() && !ep.contains('"') && !ep.contains('\\')
    });
    if ok {
        Ok(())
    } else {
        Err(BusError::Config {
            field: field.into(),
            problem: format!("{ep:?} is not an endpoint like tcp/127.0.0.1:7447"),
        })
    }
}

/// `n` distinct free TCP ports on 127.0.0.1 (bound once and released; a tiny race with other
/// programs remains, which callers handle by retrying).
pub fn free_local_ports(n: usize) -> std::io::Result<Vec<u16>> {
    let listeners = (0..n)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
        .collect::<Result<Vec<_>, _>>()?;
    listeners
        .iter()
        .map(|l| l.local_addr().map(|a| a.port()))
        .collect()
}

/// A TCP loopback endpoint string.
pub fn tcp_local(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// One service instance on the bus.
#[derive(Debug)]
pub struct Node {
    session: Session,
    topics: Topics,
    source: String,
    /// Its Events: the publisher, the epoch and the refusals folded in.
    events: Arc<events::Events>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl Drop for Node {
    /// Publish the refusals still folded in (a service that stops mid-storm says how many).
    fn drop(&mut self) {
        self.events.flush_all();
    }
}

impl Node {
    /// Join the bus as `service/instance`: declares the event publisher and, last, the
    /// liveliness token (so a peer that sees the token also sees the declarations made before).
    /// Declare subscribers with [`Node::subscriber`] *before* calling [`Node::announce`].
    pub async fn join(
        session: &Session,
        topics: Topics,
        service: &'static str,
        instance: &str,
    ) -> Result<NodeBuilder, BusError> {
        wmra_proto::topics::validate_name(instance).map_err(|e| BusError::Config {
            field: "instance".into(),
            problem: e.to_string(),
        })?;
        let events = events::declare(session, topics.event_from(service)).await?;
        Ok(NodeBuilder {
            session: session.clone(),
            source: format!("{service}/{instance}"),
            alive_key: topics.alive(service, instance),
            topics,
            service,
            events,
        })
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }
    /// The run's topics.
    pub fn topics(&self) -> &Topics {
        &self.topics
    }
    /// `service/instance`.
    pub fn source(&self) -> &str {
        &self.source
    }
    /// A header for a message this node publishes.
    pub fn header(&self) -> v1::Header {
        wmra_proto::header_in(&self.source, self.epoch())
    }
    /// The run generation stamped on this node's headers (its Events included).
    pub fn epoch(&self) -> u64 {
        self.events.epoch()
    }
    /// Stamp `epoch` on this node's headers from now on (a service that serves a new run).
    pub fn set_epoch(&self, epoch: u64) {
        self.events.set_epoch(epoch);
    }

    /// Declare a publisher of the control path (state, torque, admission, plan, clock, goal):
    /// reliable, blocking on congestion so nothing is dropped, express, at
    /// [`CONTROL_PRIORITY`] — ahead of Events and of clients at the default priority.
    pub async fn publisher(&self, key: String) -> Result<Pub, BusError> {
        Ok(Pub {
            inner: declare_pub(&self.session, key).await?,
        })
    }

    /// A publisher for a recorder's copy of the control path ([`Topics::record_state`],
    /// [`Topics::record_torque`]): congestion control `Drop` at [`RECORD_PRIORITY`], batched.
    /// A subscriber that is slow or cut off loses messages instead of holding up the
    /// publisher — and with it, at a router, every other message from this session.
    pub async fn record_publisher(&self, key: String) -> Result<Pub, BusError> {
        let inner = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Drop)
            .priority(RECORD_PRIORITY)
            .express(false)
            .await
            .map_err(zerr(|| format!("declare publisher {key}")))?;
        Ok(Pub { inner })
    }

    /// Publish an Event and log it with `tracing`. Never waits on the network: Events go
    /// to a bounded queue served by the node's sender task, at [`EVENT_PRIORITY`], below the
    /// control path. A refusal
    /// ([`EventSpec::refusal`], [`refused`]) is rate-limited per code (and per key, for a
    /// payload refused on a key): at most one a second is published and
    /// logged, the next one carrying how many were folded in meanwhile (`[+N folded]`,
    /// [`folded_count`]); a count left over is published a second later (or when the node is
    /// dropped).
    pub async fn event(&self, ev: EventSpec<'_>) {
        self.events.publish(ev).await;
    }

    /// The next message of `sub` that decodes and passes the schema check. Refused payloads
    /// become `decode_error` / `schema_mismatch` Events (refusals: rate-limited) and are
    /// skipped.
    pub async fn recv<T: Headed>(&self, sub: &Sub<T>) -> Result<T, BusError> {
        loop {
            match sub.recv_raw().await? {
                Ok(msg) => return Ok(msg),
                Err(e) => {
                    let also = sub.take_folded_like(&e);
                    self.event(refused(&sub.key, &e, e.code()).also(also)).await
                }
            }
        }
    }
}

/// A [`Node`] whose subscribers are being declared; [`NodeBuilder::announce`] declares the
/// liveliness token and yields the node.
#[derive(Debug)]
pub struct NodeBuilder {
    session: Session,
    topics: Topics,
    service: &'static str,
    source: String,
    alive_key: String,
    events: Publisher<'static>,
}

impl NodeBuilder {
    /// Declare a subscriber before announcing.
    pub async fn subscriber<T: Headed + Send + 'static>(
        &self,
        key: String,
    ) -> Result<Sub<T>, BusError> {
        subscribe(&self.session, key).await
    }
    /// The run's topics.
    pub fn topics(&self) -> &Topics {
        &self.topics
    }
    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }
    /// Declare the liveliness token: peers now see this service.
    pub async fn announce(self) -> Result<Node, BusError> {
        let token = self
            .session
            .liveliness()
            .declare_token(self.alive_key.clone())
            .await
            .map_err(zerr(|| format!("liveliness token {}", self.alive_key)))?;
        let events = Arc::new(events::Events::new(
            self.events,
            self.service,
            self.source.clone(),
        ));
        events::spawn_flusher(&events);
        Ok(Node {
            session: self.session,
            topics: self.topics,
            source: self.source,
            events,
            _token: token,
        })
    }
}

/// Priority of the control path ([`Node::publisher`]): ahead of Events ([`EVENT_PRIORITY`])
/// and of anything published at Zenoh's default priority (`Data`).
pub const CONTROL_PRIORITY: Priority = Priority::InteractiveHigh;

/// Priority of Events: below the control path and below the default.
pub const EVENT_PRIORITY: Priority = Priority::DataLow;

/// Priority of the recorder's droppable copies ([`Node::record_publisher`]): a queue of its
/// own (Zenoh's default, `Data`, carries query replies), so its congestion (a recorder cut
/// off) never marks another queue congested.
pub const RECORD_PRIORITY: Priority = Priority::DataHigh;

async fn declare_pub(session: &Session, key: String) -> Result<Publisher<'static>, BusError> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .priority(CONTROL_PRIORITY)
        .express(true)
        .await
        .map_err(zerr(|| format!("declare publisher {key}")))
}

/// Declare a typed subscriber on any session.
///
/// Zenoh hands each sample to a callback that decodes and checks it at once ([`decode_sample`]:
/// schema, sender, key) and never waits: a message that passes goes into a bounded queue
/// ([`SUB_CAPACITY`]; beyond it the newest is dropped and counted, [`Sub::overflowed`]); one that
/// is refused never queues — the first refusal of each code waits in the queue to be reported,
/// those of its code that come while it waits are only counted ([`Sub::take_folded_like`]). So garbage on one key, however
/// fast it comes, neither fills a queue nor holds Zenoh's reception of every other key.
pub async fn subscribe<T: Headed + Send + 'static>(
    session: &Session,
    key: String,
) -> Result<Sub<T>, BusError> {
    let (tx, rx) = flume::bounded(SUB_CAPACITY);
    let state = Arc::new(SubState::default());
    let st = state.clone();
    let at = key.clone();
    let inner = session
        .declare_subscriber(key.clone())
        .callback(move |sample: Sample| {
            let msg = decode_sample::<T>(&sample);
            let refusal = msg.as_ref().err().map(slot);
            if let Some(i) = refusal {
                if st.refusal_queued[i].swap(true, Ordering::AcqRel) {
                    st.folded[i].fetch_add(1, Ordering::Relaxed);
                    return;
                }
            }
            if tx.try_send(msg).is_err() {
                if let Some(i) = refusal {
                    st.refusal_queued[i].store(false, Ordering::Release);
                    st.folded[i].fetch_add(1, Ordering::Relaxed);
                } else {
                    // Zenoh's thread has no Node to fold an Event with: the log says it at
                    // the 1st, 2nd, 4th, ... drop.
                    let n = st.overflowed.fetch_add(1, Ordering::Relaxed) + 1;
                    if n.is_power_of_two() {
                        tracing::warn!(
                            "{at}: the queue of {SUB_CAPACITY} is full: {n} valid message(s) dropped so far"
                        );
                    }
                }
            }
        })
        .await
        .map_err(zerr(|| format!("declare subscriber {key}")))?;
    Ok(Sub {
        _inner: inner,
        rx,
        key,
        state,
    })
}

/// Depth of every subscriber's queue of valid messages (refused ones never queue).
pub const SUB_CAPACITY: usize = 4096;

/// The refusal codes a subscriber keeps apart ([`wmra_proto::DecodeError::code`]; the last
/// slot for any other).
const REFUSAL_CODES: [&str; 4] = [
    "decode_error",
    "schema_mismatch",
    "foreign_source",
    "wildcard_key",
];

fn slot(e: &wmra_proto::DecodeError) -> usize {
    let code = e.code();
    REFUSAL_CODES
        .iter()
        .position(|c| *c == code)
        .unwrap_or(REFUSAL_CODES.len())
}

/// What a subscriber's callback counts, per refusal code.
#[derive(Debug, Default)]
struct SubState {
    /// A refusal of this code waits in the queue to be reported.
    refusal_queued: [AtomicBool; REFUSAL_CODES.len() + 1],
    /// Refusals of this code counted but not queued since it was last taken.
    folded: [AtomicU64; REFUSAL_CODES.len() + 1],
    /// Valid messages dropped because the queue was full.
    overflowed: AtomicU64,
}

/// What to put in an Event.
#[derive(Debug, Clone)]
pub struct EventSpec<'a> {
    /// Severity.
    pub severity: v1::Severity,
    /// Machine-readable code.
    pub code: &'a str,
    /// Human-readable message.
    pub message: String,
    /// Sim step it refers to.
    pub step: Option<u64>,
    /// Sim time it refers to.
    pub t: Option<f64>,
    /// Goal it refers to (0: none).
    pub goal_id: u64,
    /// A refusal of a received message, rate-limited per group (its code, or its code and the
    /// key it came on): [`Node::event`].
    pub fold: Option<String>,
    /// Refusals this one stands for besides itself: those of its code its subscription
    /// counted while it waited to be reported.
    pub also: u64,
}

impl<'a> EventSpec<'a> {
    fn new(severity: v1::Severity, code: &'a str, message: String) -> Self {
        Self {
            severity,
            code,
            message,
            step: None,
            t: None,
            goal_id: 0,
            fold: None,
            also: 0,
        }
    }
    /// Stand for `n` more refusals of its kind besides itself.
    pub fn also(mut self, n: u64) -> Self {
        self.also = n;
        self
    }
    /// A refusal of a received message (a warning, rate-limited per code).
    pub fn refusal(code: &'a str, message: impl Into<String>) -> Self {
        Self::warn(code, message).folded()
    }
    /// Rate-limit this Event per code, as a refusal ([`Node::event`]).
    pub fn folded(mut self) -> Self {
        self.fold = Some(self.code.to_string());
        self
    }
    /// Rate-limit this Event per code and `key` (the key expression the refused message came
    /// on), as a refusal.
    pub fn folded_on(mut self, key: &str) -> Self {
        self.fold = Some(format!("{} {key}", self.code));
        self
    }
    /// An informational event.
    pub fn info(code: &'a str, message: impl Into<String>) -> Self {
        Self::new(v1::Severity::Info, code, message.into())
    }
    /// A warning.
    pub fn warn(code: &'a str, message: impl Into<String>) -> Self {
        Self::new(v1::Severity::Warn, code, message.into())
    }
    /// An error.
    pub fn error(code: &'a str, message: impl Into<String>) -> Self {
        Self::new(v1::Severity::Error, code, message.into())
    }
    /// Refer to a sim step and time.
    pub fn at(mut self, step: u64, t: f64) -> Self {
        self.step = Some(step);
        self.t = Some(t);
        self
    }
    /// Refer to a goal.
    pub fn goal(mut self, goal_id: u64) -> Self {
        self.goal_id = goal_id;
        self
    }
}

/// A publisher of prost messages.
#[derive(Debug)]
pub struct Pub {
    inner: Publisher<'static>,
}

impl Pub {
    /// Encode and publish.
    pub async fn put<T: prost::Message>(&self, msg: &T) -> Result<(), BusError> {
        self.put_bytes(wmra_proto::encode(msg)).await
    }
    /// Publish raw bytes (tests feed garbage with this).
    pub async fn put_bytes(&self, bytes: Vec<u8>) -> Result<(), BusError> {
        self.inner
            .put(bytes)
            .await
            .map_err(zerr(|| format!("put on {}", self.inner.key_expr())))
    }
}

/// A subscriber decoding messages of type `T` ([`subscribe`]).
#[derive(Debug)]
pub struct Sub<T> {
    _inner: Subscriber<()>,
    rx: flume::Receiver<Result<T, wmra_proto::DecodeError>>,
    key: String,
    state: Arc<SubState>,
}

impl<T: Headed> Sub<T> {
    fn taken(&self, msg: Result<T, wmra_proto::DecodeError>) -> Result<T, wmra_proto::DecodeError> {
        if let Err(e) = &msg {
            self.state.refusal_queued[slot(e)].store(false, Ordering::Release);
        }
        msg
    }
    /// The next payload, decoded and checked; the outer error means the channel closed. A
    /// refusal stands for itself and those of its code counted after it
    /// ([`Sub::take_folded_like`]).
    pub async fn recv_raw(&self) -> Result<Result<T, wmra_proto::DecodeError>, BusError> {
        let msg = self.rx.recv_async().await.map_err(|_| BusError::Closed {
            key: self.key.clone(),
        })?;
        Ok(self.taken(msg))
    }
    /// A payload already queued, without waiting.
    pub fn try_recv_raw(&self) -> Option<Result<T, wmra_proto::DecodeError>> {
        self.rx.try_recv().ok().map(|m| self.taken(m))
    }
    /// Refusals counted (not queued) since they were last taken, of every code: those that
    /// came while one of their code waited to be reported.
    pub fn take_folded(&self) -> u64 {
        self.state
            .folded
            .iter()
            .map(|n| n.swap(0, Ordering::Relaxed))
            .sum()
    }
    /// [`Sub::take_folded`] for the code of `e` only: the refusals the Event of `e` stands for
    /// besides itself.
    pub fn take_folded_like(&self, e: &wmra_proto::DecodeError) -> u64 {
        self.state.folded[slot(e)].swap(0, Ordering::Relaxed)
    }
    /// Valid messages dropped so far because the queue was full.
    pub fn overflowed(&self) -> u64 {
        self.state.overflowed.load(Ordering::Relaxed)
    }
    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// Decode a sample, refusing one put on another sender's key
/// ([`wmra_proto::check_key_sender`]) or on a wildcard key: Zenoh delivers a put on `wmra/**` to
/// every subscriber it matches (a `wmra/r/torque` subscriber included), so a stranger could
/// reach every topic with one message; every wmra producer puts on concrete keys.
pub fn decode_sample<T: Headed>(sample: &Sample) -> Result<T, wmra_proto::DecodeError> {
    let key = sample.key_expr().as_str();
    if wmra_proto::topics::is_wildcard(key) {
        return Err(wmra_proto::DecodeError::WildcardKey {
            message: T::NAME,
            key: key.to_string(),
        });
    }
    let msg = decode::<T>(&sample.payload().to_bytes())?;
    wmra_proto::check_key_sender(key, &msg)?;
    Ok(msg)
}

/// What a [`query_all`] collected.
#[derive(Debug)]
pub struct Answers<T> {
    /// The replies that decoded and passed the schema check, in arrival order.
    pub ok: Vec<T>,
    /// An Event for each reply refused (decode error, schema, an error reply).
    pub refused: Vec<EventSpec<'static>>,
    /// False when `timeout` passed before every queryable had answered.
    pub complete: bool,
}

/// Ask every queryable matching `selector` (all of them, every reply: a queryable may answer
/// several results under one key, which the default consolidation would cut down to one) and
/// collect the replies as `T` until they have all answered or `timeout` passes.
pub async fn query_all<T: Headed>(
    session: &Session,
    selector: &str,
    timeout: Duration,
) -> Result<Answers<T>, BusError> {
    use zenoh::query::{ConsolidationMode, QueryTarget};
    let replies = session
        .get(selector)
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .await
        .map_err(zerr(|| format!("query {selector}")))?;
    let deadline = tokio::time::Instant::now() + timeout;
    let mut out = Answers {
        ok: Vec::new(),
        refused: Vec::new(),
        complete: true,
    };
    loop {
        let reply = match tokio::time::timeout_at(deadline, replies.recv_async()).await {
            Ok(Ok(reply)) => reply,
            Ok(Err(_)) => break,
            Err(_) => {
                out.complete = false;
                tracing::warn!("{selector}: no final answer within {timeout:?}");
                break;
            }
        };
        match reply.into_result() {
            Ok(sample) => match decode_sample::<T>(&sample) {
                Ok(m) => out.ok.push(m),
                Err(e) => out
                    .refused
                    .push(refused(sample.key_expr().as_str(), &e, e.code())),
            },
            Err(e) => out.refused.push(EventSpec::warn(
                "query_error",
                format!("{selector} answered with an error: {e:?}"),
            )),
        }
    }
    Ok(out)
}

/// Tracks which instances matching a liveliness selector are alive.
#[derive(Debug)]
pub struct Liveness {
    sub: Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>,
    alive: BTreeSet<String>,
    selector: String,
}

impl Liveness {
    /// Watch `selector` (e.g. `Topics::alive_any("dynamics")`), including tokens already declared.
    pub async fn watch(session: &Session, selector: String) -> Result<Self, BusError> {
        let sub = session
            .liveliness()
            .declare_subscriber(selector.clone())
            .history(true)
            .await
            .map_err(zerr(|| format!("liveliness subscriber {selector}")))?;
        Ok(Self {
            sub,
            alive: BTreeSet::new(),
            selector,
        })
    }
    fn apply(&mut self, s: Sample) {
        let key = s.key_expr().as_str().to_string();
        match s.kind() {
            SampleKind::Put => {
                self.alive.insert(key);
            }
            SampleKind::Delete => {
                self.alive.remove(&key);
            }
        }
    }
    /// Apply every change already queued, without waiting.
    pub fn poll(&mut self) {
        while let Ok(Some(s)) = self.sub.try_recv() {
            self.apply(s);
        }
    }
    /// Wait for the next change.
    pub async fn changed(&mut self) -> Result<(), BusError> {
        let s = self.sub.recv_async().await.map_err(|_| BusError::Closed {
            key: self.selector.clone(),
        })?;
        self.apply(s);
        self.poll();
        Ok(())
    }
    /// True when at least one instance is alive.
    pub fn any(&self) -> bool {
        !self.alive.is_empty()
    }
    /// The alive keys.
    pub fn alive(&self) -> &BTreeSet<String> {
        &self.alive
    }
    /// Wait until the token `key` is alive, or `timeout` passes (returns false then).
    pub async fn wait_key(&mut self, key: &str, timeout: Duration) -> Result<bool, BusError> {
        self.poll();
        let deadline = tokio::time::Instant::now() + timeout;
        while !self.alive.contains(key) {
            match tokio::time::timeout_at(deadline, self.changed()).await {
                Ok(r) => r?,
                Err(_) => return Ok(false),
            }
        }
        Ok(true)
    }
    /// Wait until at least one instance is alive, or `timeout` passes (returns false then).
    pub async fn wait_any(&mut self, timeout: Duration) -> Result<bool, BusError> {
        self.poll();
        let deadline = tokio::time::Instant::now() + timeout;
        while !self.any() {
            match tokio::time::timeout_at(deadline, self.changed()).await {
                Ok(r) => r?,
                Err(_) => return Ok(false),
            }
        }
        Ok(true)
    }
}

/// Start `tracing` output on stderr, filtered by `RUST_LOG` (default `info`, Zenoh at `warn`
/// but for a router's flood limits: the downsampling interceptor's one line when it first
/// drops a message).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(
            "info,zenoh=warn,zenoh_transport=warn,zenoh::net::runtime::orchestrator=error,\
             zenoh::net::routing::interceptor::downsampling=info",
        )
    });
    // A second init (tests, embedded runs) is harmless: keep the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Resolves on Ctrl-C or SIGTERM: the shutdown future handed to a service's `run` by its binary.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// How many refusals of its code an Event's message says it folded in: the `N` of a trailing
/// `[+N folded]` (0 when there is none). See [`Node::event`].
pub fn folded_count(message: &str) -> u64 {
    message
        .rsplit_once("[+")
        .and_then(|(_, rest)| rest.strip_suffix(" folded]"))
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}
