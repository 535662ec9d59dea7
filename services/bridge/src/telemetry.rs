//! The Rerun side of the bridge: a [`Telemetry`] owns a `RecordingStream` and turns completed
//! plant steps, plan results, goals, events and clock changes into Rerun data on the
//! `sim_time` (duration, seconds of sim time) and `step` (sequence) timelines. It never reads
//! the wall clock (`log_time` is switched off), so a recording looks the same however fast the
//! run went. A [`Worker`] runs it on its own thread, fed by a bounded channel, off the receive
//! path.
//!
//! Entity paths are the constants of [`paths`]; the static scene is [`crate::scene`], the
//! default layout [`crate::blueprint`]. The arm's frames are the chain's (`Chain::frames`):
//! the arm rides the track (lines and arcs) and, with the rail, the rail, whose frame C
//! ([`paths::RAIL`]) is logged with them. The plots hold one series per coordinate of the
//! chain (`chain.joint_names()`, [`paths::tau_names`]).

use std::collections::HashMap;
use std::time::Duration;

use rerun::RecordingStream;
use wmra_model::chain::{Chain, S};
use wmra_proto::v1;

pub use crate::names::{paths, SIM_TIME, STEP};
use crate::recorder::StepRecord;

/// Settings of the telemetry (from [`crate::Params`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetrySettings {
    /// Logged steps per tool-trail segment.
    pub trail_segment: usize,
    /// Logged steps whose transforms and scalars are sent together (one chunk per entity).
    pub column_batch: usize,
    /// Wall time after which a partial batch is sent anyway (a live viewer's latency).
    pub live_interval: Duration,
    /// Samples of a planned path drawn in Cartesian space.
    pub plan_samples: usize,
    /// Log the workspace point sets.
    pub workspace: bool,
    /// Show them in the 3D view from the start (else they are there, switched off).
    pub show_workspace: bool,
    /// Longest wait for the sink when flushing at the end.
    pub flush_timeout: Duration,
}

/// Counts of what was logged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TelemetryStats {
    /// Plant steps logged.
    pub steps: u64,
    /// Plans drawn.
    pub plans: u64,
    /// Events logged.
    pub events: u64,
    /// Logging calls that failed.
    pub errors: u64,
    /// Messages dropped because the sink was stuck (see [`Worker`]).
    pub dropped: u64,
}

/// One message to the logging thread.
#[derive(Debug, Clone)]
pub enum Msg {
    /// A completed (and selected) plant step.
    Step(Box<StepRecord>),
    /// A plan result, at the step and time it takes effect.
    Plan {
        /// Admission step.
        step: u64,
        /// Its sim time.
        t: f64,
        /// The result.
        plan: Box<v1::PlanResult>,
    },
    /// A goal (its target is drawn when its plan result arrives).
    Goal(Box<v1::Goal>),
    /// An event, at the step and time it refers to (or the latest known).
    Event {
        /// Step.
        step: u64,
        /// Sim time.
        t: f64,
        /// The event.
        event: Box<v1::Event>,
    },
    /// A clock change.
    Clock(Box<v1::ClockStatus>),
}

/// The Rerun logger.
#[derive(Debug)]
pub struct Telemetry {
    rec: RecordingStream,
    chain: Chain,
    /// `chain.dof()`: the entries of every joint vector, the series per plotted quantity.
    dof: usize,
    settings: TelemetrySettings,
    trail: Vec<[f32; 3]>,
    trail_segments: u64,
    series: Vec<SeriesBuf>,
    poses: Vec<PoseBuf>,
    buffered_steps: usize,
    last_send: std::time::Instant,
    goals: HashMap<u64, [f64; 3]>,
    /// Goal, label, colour, where its label goes.
    goal_markers: Vec<([f32; 3], String, rerun::Color, [f32; 3])>,
    stats: TelemetryStats,
}

type LogResult = Result<(), rerun::RecordingStreamError>;

/// A step as a sequence value.
fn seq(step: u64) -> i64 {
    i64::try_from(step).unwrap_or(i64::MAX)
}

/// Sim time in whole nanoseconds (rounded), as both logging paths stamp it.
pub fn sim_nanos(t: f64) -> i64 {
    let n = (t.max(0.0) * 1e9).round();
    if n >= i64::MAX as f64 {
        i64::MAX
    } else {
        n as i64
    }
}

/// The poses in frame 0 of the chain's frames at `q`: frame B, frames 1-3 and the tool
/// (`Chain::frames`), and with a rail frame C, the carriage on the track below it (at `s`,
/// z = 0). What the Rerun logging and the MCAP `/tf` both draw.
pub fn arm_poses(
    chain: &Chain,
    q: &wmra_model::Vector5<f64>,
) -> (
    [nalgebra::Isometry3<f64>; 5],
    Option<nalgebra::Isometry3<f64>>,
) {
    let rail = chain.rail().map(|_| chain.base_frame(q[S], 0.0));
    (chain.frames(q), rail)
}

/// The plotted quantities, in a fixed order: `plots/<base>/<name>`, one series per joint (per
/// torque entry where the flag is set), `dof` of them each.
const SERIES_BASES: [(&str, bool); 8] = [
    (paths::Q, false),
    (paths::Q_REF, false),
    (paths::QD, false),
    (paths::QD_REF, false),
    (paths::TAU, true),
    (paths::TAU_FF, true),
    (paths::TAU_FB, true),
    (paths::ERROR, false),
];

/// Scalars waiting to be sent as one chunk per series (`send_columns`).
#[derive(Debug, Default)]
struct SeriesBuf {
    path: String,
    steps: Vec<i64>,
    nanos: Vec<i64>,
    values: Vec<f64>,
}

/// Link-frame poses waiting to be sent as one chunk per frame.
#[derive(Debug, Default)]
struct PoseBuf {
    path: String,
    steps: Vec<i64>,
    nanos: Vec<i64>,
    translations: Vec<[f32; 3]>,
    rotations: Vec<rerun::Quaternion>,
}

/// The tool trail: wider than the planned path and of another colour, so that it shows on it.
fn trail_color() -> rerun::Color {
    rerun::Color::from_rgb(255, 190, 40)
}
const TRAIL_RADIUS: f32 = 0.004;
fn plan_color() -> rerun::Color {
    rerun::Color::from_rgb(80, 160, 255)
}
const PLAN_RADIUS: f32 = 0.0015;
/// How far from its goal a goal's label sits, m.
const GOAL_LABEL_OFFSET: f32 = 0.06;

/// Where the label of a goal at `p` goes: [`GOAL_LABEL_OFFSET`] beyond it, horizontally away
/// from `base` (the carriage at the plan's end), a little higher; straight above without one.
fn label_spot(p: [f32; 3], base: Option<[f32; 3]>) -> [f32; 3] {
    let d = base
        .map(|b| [p[0] - b[0], p[1] - b[1]])
        .unwrap_or([0.0, 0.0]);
    let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
    if n > 1e-3 {
        let k = GOAL_LABEL_OFFSET / n;
        [
            p[0] + k * d[0],
            p[1] + k * d[1],
            p[2] + 0.3 * GOAL_LABEL_OFFSET,
        ]
    } else {
        [p[0], p[1], p[2] + GOAL_LABEL_OFFSET]
    }
}
/// Line widths in the 2D projections, in UI points (their scale changes with the view).
const TRAIL_POINTS_2D: f32 = 1.5;
const PLAN_POINTS_2D: f32 = 0.75;

/// `p` on the plane of `axes` (see [`paths::PLANES`]).
fn project(p: &[f32; 3], axes: [usize; 2]) -> [f32; 2] {
    [p[axes[0]], p[axes[1]]]
}

/// `projections/<plane>/path/<what>`.
fn projection_path(plane: &str, what: &str) -> String {
    format!("{}/{plane}/path/{what}", paths::PROJECTIONS)
}

fn v3(p: &wmra_model::Vector3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

impl Telemetry {
    /// A logger on `rec` for `chain`. Switches off the wall-clock `log_time` timeline.
    pub fn new(rec: RecordingStream, chain: Chain, settings: TelemetrySettings) -> Self {
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let dof = chain.dof();
        let joints = chain.joint_names();
        let mut series: Vec<SeriesBuf> = SERIES_BASES
            .iter()
            .flat_map(|(base, tau)| {
                let names = if *tau { paths::tau_names(dof) } else { joints };
                names.iter().map(move |n| SeriesBuf {
                    path: format!("{base}/{n}"),
                    ..SeriesBuf::default()
                })
            })
            .collect();
        series.push(SeriesBuf {
            path: format!("{}/tool", paths::ERROR),
            ..SeriesBuf::default()
        });
        Self {
            series,
            // The link frames, then frame C of the rail (with one).
            poses: paths::FRAMES
                .iter()
                .chain(chain.rail().map(|_| &paths::RAIL))
                .map(|p| PoseBuf {
                    path: (*p).to_string(),
                    ..PoseBuf::default()
                })
                .collect(),
            buffered_steps: 0,
            last_send: std::time::Instant::now(),
            rec,
            chain,
            dof,
            settings,
            trail: Vec::new(),
            trail_segments: 0,
            goals: HashMap::new(),
            goal_markers: Vec::new(),
            stats: TelemetryStats::default(),
        }
    }

    /// What has been logged.
    pub fn stats(&self) -> TelemetryStats {
        self.stats
    }

    /// The recording stream.
    pub fn recording(&self) -> &RecordingStream {
        &self.rec
    }

    /// Send the default blueprint and log the static scene (first, so that a bridge joining a
    /// run mid-way still shows it).
    pub fn start(&mut self) {
        let layout = crate::blueprint::Layout::new(&self.chain, self.settings.show_workspace);
        let r = crate::blueprint::send(&self.rec, layout);
        self.count(r);
        let r = crate::scene::log_static(&self.rec, &self.chain, self.settings.workspace);
        self.count(r);
        // Out to the sink before any step, so a viewer (or file) has the scene first.
        self.flush();
    }

    fn count(&mut self, r: LogResult) {
        if let Err(e) = r {
            self.stats.errors += 1;
            if self.stats.errors.is_power_of_two() {
                tracing::warn!("rerun logging failed ({} so far): {e}", self.stats.errors);
            }
        }
    }

    fn at(&self, step: u64, t: f64) {
        self.rec.set_time_sequence(STEP, seq(step));
        self.rec
            .set_time(SIM_TIME, rerun::TimeCell::from_duration_nanos(sim_nanos(t)));
    }

    /// Handle one message.
    pub fn handle(&mut self, msg: Msg) {
        let r = match msg {
            Msg::Step(r) => self.log_step(&r),
            Msg::Plan { step, t, plan } => self.log_plan(step, t, &plan),
            Msg::Goal(g) => {
                if let Ok(p) = wmra_proto::check::vec3("Goal.target", g.target.as_ref()) {
                    if self.goals.len() > 10_000 {
                        self.goals.clear();
                    }
                    self.goals.insert(g.id, p);
                }
                Ok(())
            }
            Msg::Event { step, t, event } => self.log_event(step, t, &event),
            Msg::Clock(c) => self.log_clock(&c).and_then(|()| self.send_columns()),
        };
        self.count(r);
    }

    /// Log one plant step: link frames, trail, scalars.
    pub fn log_step(&mut self, r: &StepRecord) -> LogResult {
        let s = &r.state;
        self.at(s.step, s.t);
        let q = s.q.to_vector5();
        let (frames, rail) = arm_poses(&self.chain, &q);
        let (k, ns) = (seq(s.step), sim_nanos(s.t));
        for (b, f) in self.poses.iter_mut().zip(frames.iter().chain(rail.iter())) {
            let tr = f.translation.vector;
            let rq = f.rotation.coords; // (x, y, z, w)
            b.steps.push(k);
            b.nanos.push(ns);
            b.translations.push([tr.x as f32, tr.y as f32, tr.z as f32]);
            b.rotations.push(rerun::Quaternion::from_xyzw([
                rq.x as f32,
                rq.y as f32,
                rq.z as f32,
                rq.w as f32,
            ]));
        }
        let tool = s
            .tool
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .unwrap_or_else(|| v3(&frames[4].translation.vector));
        self.push_trail(tool)?;

        let t = &r.torque;
        let dof = self.dof;
        let mut plot = |series: usize, v: &[f64]| {
            for (j, x) in v.iter().take(dof).enumerate() {
                let b = &mut self.series[series * dof + j];
                b.steps.push(k);
                b.nanos.push(ns);
                b.values.push(*x);
            }
        };
        plot(0, &s.q);
        plot(2, &s.qd);
        plot(4, &t.tau);
        if let Some(v) = &t.q_ref {
            plot(1, v);
            let mut err = *v;
            for (e, x) in err.iter_mut().zip(s.q.iter()) {
                *e -= x;
            }
            plot(7, &err);
        }
        if let Some(v) = &t.qd_ref {
            plot(3, v);
        }
        if let Some(v) = &t.feedforward {
            plot(5, v);
        }
        if let Some(v) = &t.feedback {
            plot(6, v);
        }
        if let Some(v) = &t.q_ref {
            let p_ref = self.chain.tool_position(&v.to_vector5());
            // `plots/error/tool`, after the per-joint series.
            let b = &mut self.series[SERIES_BASES.len() * dof];
            b.steps.push(k);
            b.nanos.push(ns);
            b.values.push((p_ref - frames[4].translation.vector).norm());
        }
        self.buffered_steps += 1;
        if self.buffered_steps >= self.settings.column_batch
            || self.last_send.elapsed() >= self.settings.live_interval
        {
            self.send_columns()?;
        }
        self.stats.steps += 1;
        Ok(())
    }

    /// Send the buffered link poses and scalars, one chunk per entity with its `step` and
    /// `sim_time` columns: far cheaper than a log call per value. The batch size only changes
    /// how the data is chunked, never what is logged.
    fn send_columns(&mut self) -> LogResult {
        self.buffered_steps = 0;
        self.last_send = std::time::Instant::now();
        for b in &mut self.poses {
            if b.steps.is_empty() {
                continue;
            }
            let steps = rerun::TimeColumn::new_sequence(STEP, b.steps.drain(..));
            let times = rerun::TimeColumn::new_duration_nanos(SIM_TIME, b.nanos.drain(..));
            let columns = rerun::Transform3D::new()
                .with_many_translation(b.translations.drain(..))
                .with_many_quaternion(b.rotations.drain(..))
                .columns_of_unit_batches()?;
            self.rec
                .send_columns(b.path.as_str(), [steps, times], columns)?;
        }
        for b in &mut self.series {
            if b.values.is_empty() {
                continue;
            }
            let steps = rerun::TimeColumn::new_sequence(STEP, b.steps.drain(..));
            let times = rerun::TimeColumn::new_duration_nanos(SIM_TIME, b.nanos.drain(..));
            let values = std::mem::take(&mut b.values);
            self.rec.send_columns(
                b.path.as_str(),
                [steps, times],
                rerun::Scalars::new(values).columns_of_unit_batches()?,
            )?;
        }
        Ok(())
    }

    /// Extend the trail. The tail (at most `trail_segment` + 1 points) is re-logged at every
    /// logged step; when it is full it is logged once more as the next segment entity and a
    /// new tail starts at its last point. So every logged step costs a bounded strip and the
    /// whole trail stays visible at full resolution, however long the run.
    /// The trail is drawn in 3D (`world/tool_trail`) and in each projection
    /// (`projections/<plane>/path/tool`), with the same segments.
    fn push_trail(&mut self, p: [f32; 3]) -> LogResult {
        self.trail.push(p);
        let full = self.trail.len() > self.settings.trail_segment;
        if full {
            let segment = format!("s{:05}", self.trail_segments);
            self.log_trail(&segment)?;
            self.trail_segments += 1;
            self.trail.drain(..self.trail.len() - 1);
        }
        self.log_trail("tail")
    }

    fn log_trail(&self, name: &str) -> LogResult {
        self.rec.log(
            format!("{}/{name}", paths::TRAIL),
            &rerun::LineStrips3D::new([self.trail.iter().copied()])
                .with_colors([trail_color()])
                .with_radii([TRAIL_RADIUS]),
        )?;
        for (plane, axes) in paths::PLANES {
            self.rec.log(
                projection_path(plane, &format!("tool/{name}")),
                &rerun::LineStrips2D::new([self.trail.iter().map(|p| project(p, axes))])
                    .with_colors([trail_color()])
                    .with_radii([rerun::Radius::new_ui_points(TRAIL_POINTS_2D)]),
            )?;
        }
        Ok(())
    }

    /// Draw a plan result: the goal marker and, for an accepted plan, the Cartesian path.
    pub fn log_plan(&mut self, step: u64, t: f64, plan: &v1::PlanResult) -> LogResult {
        self.at(step, t);
        let requested = self.goals.remove(&plan.goal_id);
        match &plan.outcome {
            Some(v1::plan_result::Outcome::Trajectory(traj)) => {
                let pts =
                    crate::path::cartesian_path(&self.chain, traj, self.settings.plan_samples);
                if !pts.is_empty() {
                    // Unlabelled: the goal's label says which goal it is.
                    self.rec.log(
                        paths::PLAN_PATH,
                        &rerun::LineStrips3D::new([pts.iter().copied()])
                            .with_colors([plan_color()])
                            .with_radii([PLAN_RADIUS]),
                    )?;
                    for (plane, axes) in paths::PLANES {
                        self.rec.log(
                            projection_path(plane, "plan"),
                            &rerun::LineStrips2D::new([pts.iter().map(|p| project(p, axes))])
                                .with_colors([plan_color()])
                                .with_radii([rerun::Radius::new_ui_points(PLAN_POINTS_2D)]),
                        )?;
                    }
                }
                let dof = self.dof;
                let target_q =
                    wmra_proto::check::joints("Trajectory.target_q", &traj.target_q, dof).ok();
                let target = requested
                    .map(|p| p.map(|x| x as f32))
                    .or_else(|| target_q.map(|q| v3(&self.chain.tool_position(&q))));
                if let Some(p) = target {
                    // The label beyond the goal, away from the carriage that will stand at the
                    // plan's end: the arm lies between the two, so the label never covers it.
                    let base = target_q.map(|q| v3(&self.chain.frames(&q)[0].translation.vector));
                    self.goal_markers.push((
                        p,
                        format!("goal {}", plan.goal_id),
                        rerun::Color::from_rgb(40, 200, 80),
                        label_spot(p, base),
                    ));
                }
                self.stats.plans += 1;
            }
            Some(v1::plan_result::Outcome::Rejected(rej)) => {
                if let Some(p) = requested {
                    let p = p.map(|x| x as f32);
                    self.goal_markers.push((
                        p,
                        format!("goal {} rejected: {}", plan.goal_id, rej.code),
                        rerun::Color::from_rgb(230, 40, 40),
                        label_spot(p, None),
                    ));
                }
            }
            None => {}
        }
        if self.goal_markers.len() > 256 {
            self.goal_markers.remove(0);
        }
        if !self.goal_markers.is_empty() {
            self.rec.log(
                paths::GOAL,
                &rerun::Points3D::new(self.goal_markers.iter().map(|m| m.0))
                    .with_colors(self.goal_markers.iter().map(|m| m.2))
                    // Smaller than the tool's marker: a reached goal hides inside the tool.
                    .with_radii([0.008]),
            )?;
            self.rec.log(
                paths::GOAL_LABELS,
                &rerun::Points3D::new(self.goal_markers.iter().map(|m| m.3))
                    .with_labels(self.goal_markers.iter().map(|m| m.1.clone()))
                    .with_colors(self.goal_markers.iter().map(|m| m.2))
                    .with_radii([0.001]),
            )?;
            for (plane, axes) in paths::PLANES {
                self.rec.log(
                    projection_path(plane, "goal"),
                    &rerun::Points2D::new(self.goal_markers.iter().map(|m| project(&m.0, axes)))
                        .with_labels(self.goal_markers.iter().map(|m| m.1.clone()))
                        .with_colors(self.goal_markers.iter().map(|m| m.2))
                        .with_radii([rerun::Radius::new_ui_points(4.0)]),
                )?;
            }
        }
        Ok(())
    }

    /// Log an event as a text log on `events/<source>`.
    pub fn log_event(&mut self, step: u64, t: f64, ev: &v1::Event) -> LogResult {
        self.at(step, t);
        let level = match v1::Severity::try_from(ev.severity) {
            Ok(v1::Severity::Error) => rerun::TextLogLevel::ERROR,
            Ok(v1::Severity::Warn) => rerun::TextLogLevel::WARN,
            _ => rerun::TextLogLevel::INFO,
        };
        // The source leads: the default layout hides the entity path column (too narrow to
        // read), and the body is what shows.
        let mut text = format!("{}: [{}] {}", ev.source, ev.code, ev.message);
        if ev.goal_id != 0 {
            text.push_str(&format!(" (goal {})", ev.goal_id));
        }
        self.rec.log(
            format!("{}/{}", paths::EVENTS, source_part(&ev.source)),
            &rerun::TextLog::new(text).with_level(level),
        )?;
        self.stats.events += 1;
        Ok(())
    }

    /// Log a clock change on `events/clock`.
    pub fn log_clock(&mut self, c: &v1::ClockStatus) -> LogResult {
        self.at(c.step, c.t);
        let phase = v1::ClockPhase::try_from(c.phase)
            .map(|p| p.as_str_name())
            .unwrap_or("CLOCK_PHASE_UNKNOWN");
        let mode = v1::ClockMode::try_from(c.mode)
            .map(|p| p.as_str_name())
            .unwrap_or("CLOCK_MODE_UNKNOWN");
        let mut text = format!(
            "{} ({}) at step {}: {}",
            phase.trim_start_matches("CLOCK_PHASE_"),
            mode.trim_start_matches("CLOCK_MODE_").to_lowercase(),
            c.step,
            c.reason
        );
        if c.phase == v1::ClockPhase::Finished as i32 {
            text.push_str(if c.success {
                " (success)"
            } else {
                " (failure)"
            });
        }
        if c.missed_deadlines > 0 {
            text.push_str(&format!("; {} missed deadlines", c.missed_deadlines));
        }
        let level = if c.phase == v1::ClockPhase::Paused as i32
            || (c.phase == v1::ClockPhase::Finished as i32 && !c.success)
        {
            rerun::TextLogLevel::WARN
        } else {
            rerun::TextLogLevel::INFO
        };
        self.rec.log(
            format!("{}/clock", paths::EVENTS),
            &rerun::TextLog::new(text).with_level(level),
        )
    }

    /// Send what is buffered and flush the sink (bounded by `flush_timeout`).
    pub fn flush(&mut self) {
        let r = self.send_columns();
        self.count(r);
        if let Err(e) = self.rec.flush_with_timeout(self.settings.flush_timeout) {
            tracing::warn!("rerun flush: {e}");
        }
    }
}

/// An entity-path-safe form of an event's source (`planner/default` → `planner`).
fn source_part(source: &str) -> String {
    let head = source.split('/').next().unwrap_or("");
    let s: String = head
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
        .take(32)
        .collect();
    if s.is_empty() || s == "clock" {
        "unknown".into()
    } else {
        s
    }
}

/// The logging thread: a [`Telemetry`] fed through a bounded channel, so the receive path
/// only pays for a channel send. A full channel makes the sender wait (nothing is dropped:
/// the recording stays a function of the run, not of machine speed) — unless the sink takes
/// nothing for `stall_timeout` (a gRPC viewer that went away mid-connect, a blocked disk):
/// then Rerun messages are dropped, counted and reported, while the sink stays full, so that a
/// stuck sink can never hold up the run or the JSONL recording.
#[derive(Debug)]
pub struct Worker {
    tx: tokio::sync::mpsc::Sender<Msg>,
    handle: Option<std::thread::JoinHandle<()>>,
    stats: std::sync::Arc<std::sync::Mutex<TelemetryStats>>,
    done: tokio::sync::oneshot::Receiver<()>,
    ready: Option<tokio::sync::oneshot::Receiver<()>>,
    stall_timeout: Duration,
    finish_timeout: Duration,
    stalled: std::sync::atomic::AtomicBool,
    dropped: std::sync::atomic::AtomicU64,
}

impl Worker {
    /// Start the thread: it sends the blueprint and logs the static scene before anything else.
    /// `stall_timeout`: how long a full queue may block a sender before messages are dropped.
    pub fn spawn(
        mut tel: Telemetry,
        capacity: usize,
        stall_timeout: Duration,
    ) -> std::io::Result<Self> {
        let (tx, mut rx) = tokio::sync::mpsc::channel::<Msg>(capacity.max(1));
        let (ready_tx, ready) = tokio::sync::oneshot::channel();
        let (done_tx, done) = tokio::sync::oneshot::channel();
        let stats = std::sync::Arc::new(std::sync::Mutex::new(TelemetryStats::default()));
        let stats_out = stats.clone();
        let finish_timeout = tel.settings.flush_timeout + Duration::from_secs(5);
        let handle = std::thread::Builder::new()
            .name("wmra-bridge-rerun".into())
            .spawn(move || {
                tel.start();
                let _ = ready_tx.send(());
                while let Some(msg) = rx.blocking_recv() {
                    tel.handle(msg);
                }
                tel.flush();
                if let Ok(mut s) = stats_out.lock() {
                    *s = tel.stats();
                }
                // Dropping the stream finalises a file sink (its footer).
                drop(tel);
                let _ = done_tx.send(());
            })?;
        Ok(Self {
            tx,
            handle: Some(handle),
            stats,
            done,
            ready: Some(ready),
            stall_timeout,
            finish_timeout,
            stalled: std::sync::atomic::AtomicBool::new(false),
            dropped: std::sync::atomic::AtomicU64::new(0),
        })
    }

    /// Wait until the blueprint and the static scene have been logged.
    pub async fn ready(&mut self) {
        if let Some(r) = self.ready.take() {
            let _ = r.await;
        }
    }

    /// Queue a message (waits while the queue is full, at most `stall_timeout`).
    pub async fn send(&self, msg: Msg) {
        use std::sync::atomic::Ordering::Relaxed;
        use tokio::sync::mpsc::error::{SendTimeoutError, TrySendError};
        if self.stalled.load(Relaxed) {
            match self.tx.try_send(msg) {
                Ok(()) => {
                    self.stalled.store(false, Relaxed);
                    tracing::warn!(
                        "the Rerun sink takes data again ({} messages were dropped)",
                        self.dropped.load(Relaxed)
                    );
                }
                Err(TrySendError::Full(_)) => {
                    self.dropped.fetch_add(1, Relaxed);
                }
                Err(TrySendError::Closed(_)) => {}
            }
            return;
        }
        match self.tx.send_timeout(msg, self.stall_timeout).await {
            Ok(()) => {}
            Err(SendTimeoutError::Timeout(_)) => {
                self.stalled.store(true, Relaxed);
                self.dropped.fetch_add(1, Relaxed);
                tracing::error!(
                    "the Rerun sink has taken nothing for {:.1} s (stall_timeout): dropping Rerun \
                     data while it is stuck; the JSONL recording is not affected",
                    self.stall_timeout.as_secs_f64()
                );
            }
            Err(SendTimeoutError::Closed(_)) => {
                tracing::warn!("rerun logging thread has stopped");
            }
        }
    }

    /// Close the queue, let the thread log what is queued, flush and close the stream, and
    /// return its counts. Waits at most `flush_timeout` + 5 s; a thread stuck in its sink
    /// after that is left behind (with a warning) rather than holding up the end of the run.
    pub async fn finish(self) -> TelemetryStats {
        let Self {
            tx,
            handle,
            stats,
            done,
            finish_timeout,
            dropped,
            ..
        } = self;
        drop(tx);
        match tokio::time::timeout(finish_timeout, done).await {
            Ok(Ok(())) => {
                // The thread has nothing left to do but return.
                if let Some(h) = handle {
                    let _ = tokio::task::spawn_blocking(move || h.join()).await;
                }
            }
            Err(_) => tracing::error!(
                "the Rerun sink did not finish within {:.1} s: leaving it behind",
                finish_timeout.as_secs_f64()
            ),
            Ok(Err(_)) => tracing::error!("rerun logging thread panicked"),
        }
        let mut stats = stats.lock().map(|s| *s).unwrap_or_default();
        stats.dropped = dropped.into_inner();
        stats
    }
}
