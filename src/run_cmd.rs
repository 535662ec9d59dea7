//! `wmra run`: one goal from the home pose, with every service of the co-simulation in this
//! process (over loopback Zenoh, or `--fused` without the bus); its flags and its run.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use clap::ValueEnum;
use wmra_bus::ServiceParams;
use wmra_proto::v1;
use wmra_sim::embedded::{self, RunOptions};

use crate::args::{load_chain, parse_xyz, seconds};
use wmra_sim::goal_duration;

/// Default Rerun viewer address for `--connect`.
pub const DEFAULT_VIEWER: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Track policy names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrackPolicyArg {
    /// Keep y_b if the goal is reachable there, else the nearest y_b that reaches it.
    Nearest,
    /// Hold y_b (s) at --track and z_b at --rail.
    Fixed,
    /// The reachable y_b with the largest manipulability.
    Manipulability,
}

/// Path kinds on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PathArg {
    /// The paper's cubic (eq. 20-26).
    Cubic,
    /// Quintic (zero acceleration at both ends).
    Quintic,
}

/// Goal options shared by `run` and `goal`.
#[derive(Debug, Clone, clap::Args)]
pub struct GoalOptionArgs {
    /// Motion duration, seconds (default: the shortest within the velocity limits).
    #[arg(long, value_name = "SECONDS", value_parser = goal_duration)]
    pub duration: Option<f64>,
    /// A tool via point X,Y,Z in metres before the goal (repeatable).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz)]
    pub via: Vec<[f64; 3]>,
    /// Solve without joint and track limits (to reproduce the paper's example).
    #[arg(long)]
    pub ignore_limits: bool,
    /// How the track position is chosen.
    #[arg(long, value_enum, default_value_t = TrackPolicyArg::Nearest)]
    pub track_policy: TrackPolicyArg,
    /// y_b (or s, the arc length on a model with a [track]) in metres for --track-policy fixed
    /// (setting it implies fixed).
    #[arg(long, value_name = "M")]
    pub track: Option<f64>,
    /// z_b in metres (the rail, on a model with a [rail]) for --track-policy fixed (setting it
    /// implies fixed; absent: where the base is). Refused by a model without a rail.
    #[arg(long, value_name = "M")]
    pub rail: Option<f64>,
    /// Joint path kind.
    #[arg(long, value_enum, default_value_t = PathArg::Cubic)]
    pub path: PathArg,
}

impl GoalOptionArgs {
    pub(crate) fn options(&self) -> anyhow::Result<v1::GoalOptions> {
        let policy = match (self.track_policy, self.track.or(self.rail)) {
            (_, Some(_)) | (TrackPolicyArg::Fixed, None) => v1::TrackPolicy::Fixed,
            (TrackPolicyArg::Nearest, None) => v1::TrackPolicy::Nearest,
            (TrackPolicyArg::Manipulability, None) => v1::TrackPolicy::Manipulability,
        };
        if policy == v1::TrackPolicy::Fixed && self.track.is_none() && self.rail.is_none() {
            bail!("--track-policy fixed needs --track Y_B (metres)");
        }
        Ok(v1::GoalOptions {
            ignore_limits: self.ignore_limits,
            track_policy: policy as i32,
            track_position: self.track,
            path: match self.path {
                PathArg::Cubic => v1::PathKind::Cubic,
                PathArg::Quintic => v1::PathKind::Quintic,
            } as i32,
            rail_position: self.rail,
        })
    }
}

/// `wmra run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Tool goal X,Y,Z in metres (frame 0: the track runs along +y).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz)]
    pub goal: [f64; 3],
    /// Goal options.
    #[command(flatten)]
    pub goal_options: GoalOptionArgs,
    /// Write one JSON object per plant step: {"step","t","q","qd","tau"}.
    #[arg(long, value_name = "FILE.jsonl")]
    pub record: Option<PathBuf>,
    /// Write the run as MCAP as it goes (Foxglove, Rerun, ROS tools; the channels of
    /// `wmra export`), with or without --fused.
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// Save the Rerun recording to a file.
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default address if no URL is given).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_VIEWER)]
    pub connect: Option<String>,
    /// Spawn a Rerun viewer (needs `rerun` on PATH: pip install rerun-sdk==0.36.3).
    #[arg(long)]
    pub spawn: bool,
    /// Log every Nth plant step to Rerun (default: the bridge's, ~100 Hz of sim time), >= 1.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub every: Option<u64>,
    /// Model file (TOML).
    #[arg(long, value_name = "FILE.toml")]
    pub model: Option<PathBuf>,
    /// Plant parameters (TOML).
    #[arg(long, value_name = "FILE.toml")]
    pub plant_params: Option<PathBuf>,
    /// Planner parameters (TOML).
    #[arg(long, value_name = "FILE.toml")]
    pub planner_params: Option<PathBuf>,
    /// Dynamics parameters (TOML).
    #[arg(long, value_name = "FILE.toml")]
    pub dynamics_params: Option<PathBuf>,
    /// Bridge parameters (TOML).
    #[arg(long, value_name = "FILE.toml")]
    pub bridge_params: Option<PathBuf>,
    /// Control period, seconds (overrides the plant parameters).
    #[arg(long, value_name = "SECONDS")]
    pub dt: Option<f64>,
    /// RK4 sub-steps per control period.
    #[arg(long)]
    pub substeps: Option<u32>,
    /// Run id (key namespace wmra/<run>/...).
    #[arg(long, default_value = "embedded")]
    pub run: String,
    /// Give up after this many wall-clock seconds, (0, one year].
    #[arg(long, default_value_t = 600.0, value_name = "SECONDS", value_parser = seconds)]
    pub timeout: f64,
    /// Run the same cores in one loop, without the bus (no Rerun output; the record is
    /// byte-identical to the bus run's).
    #[arg(long, conflicts_with_all = ["save", "connect", "spawn"])]
    pub fused: bool,
    /// The plant writes checkpoints into DIR (every `checkpoint_every` steps and at each
    /// admission).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["resume", "fused"])]
    pub checkpoint: Option<PathBuf>,
    /// The plant continues the run from DIR's checkpoint (a new run when there is none).
    #[arg(long, value_name = "DIR", conflicts_with = "fused")]
    pub resume: Option<PathBuf>,
    /// A fault script (TOML, `wmra_plant::faults`): drops, delays and corrupt payloads by sim
    /// step (kills and pauses need separate processes: `wmra chaos`).
    #[arg(long, value_name = "FILE.toml", conflicts_with = "fused")]
    pub faults: Option<PathBuf>,
    /// How the services reach one another: one shared Zenoh session (no socket between them),
    /// or a session each, peers on loopback tcp. The record is the same byte for byte.
    #[arg(long, value_enum, default_value_t, conflicts_with = "fused")]
    pub sessions: wmra_sim::embedded::Sessions,
}

/// A service's parameter file (read by the one service-kit loader), or its defaults; the
/// caller validates after applying its flags.
fn params_file<P: ServiceParams>(path: Option<&Path>, flag: &str) -> anyhow::Result<P> {
    P::load(path).with_context(|| match path {
        Some(p) => format!("{flag} {}", p.display()),
        None => flag.to_string(),
    })
}

impl RunArgs {
    /// Build the run's options (reads the files, validates).
    pub fn options(&self) -> anyhow::Result<RunOptions> {
        let mut o = RunOptions::new(self.goal);
        o.model = load_chain(self.model.as_deref())?;
        o.duration = self.goal_options.duration;
        o.via = self.goal_options.via.clone();
        o.goal_options = self.goal_options.options()?;
        o.plant = params_file(self.plant_params.as_deref(), "--plant-params")?;
        if let Some(dt) = self.dt {
            o.plant.dt = dt;
        }
        if let Some(n) = self.substeps {
            o.plant.substeps = n;
        }
        if let Some(d) = &self.checkpoint {
            o.plant.checkpoint_dir = Some(d.clone());
        }
        if let Some(d) = &self.resume {
            o.plant.checkpoint_dir = Some(d.clone());
            o.plant.resume = true;
        }
        o.sessions = self.sessions;
        if let Some(path) = &self.faults {
            let script = wmra_plant::faults::FaultScript::load(path)?;
            if let Some(f) = script.faults.iter().find(|f| {
                matches!(
                    f.kind,
                    wmra_plant::faults::Kind::Kill { .. } | wmra_plant::faults::Kind::Pause { .. }
                )
            }) {
                bail!(
                    "--faults {}: {} needs separate processes: run the script with `wmra chaos {}`",
                    path.display(),
                    f.describe(),
                    path.display()
                );
            }
            o.plant.faults = script.plant_side();
            o.faults = script.driver_side();
        }
        o.plant
            .validate(&o.model)
            .context("plant parameters (--plant-params, --dt, --substeps)")?;
        o.planner = params_file::<wmra_planner::Params>(
            self.planner_params.as_deref(),
            "--planner-params",
        )?;
        o.planner
            .validate(&o.model)
            .context("planner parameters (--planner-params)")?;
        o.dynamics = params_file::<wmra_dynamics::Params>(
            self.dynamics_params.as_deref(),
            "--dynamics-params",
        )?;
        o.dynamics
            .validate(&o.model)
            .context("dynamics parameters (--dynamics-params)")?;
        o.bridge = params_file(self.bridge_params.as_deref(), "--bridge-params")?;
        if let Some(n) = self.every {
            o.bridge.every = n;
        }
        o.bridge
            .validate(&o.model)
            .context("bridge parameters (--bridge-params, --every)")?;
        o.record = self.record.clone();
        o.mcap = self.mcap.clone();
        o.rerun = if let Some(p) = &self.save {
            wmra_bridge::RerunSink::Save(p.clone())
        } else if let Some(url) = &self.connect {
            wmra_bridge::RerunSink::Connect(url.clone())
        } else if self.spawn {
            wmra_bridge::RerunSink::Spawn
        } else {
            wmra_bridge::RerunSink::None
        };
        o.run_id = self.run.clone();
        o.timeout = Duration::try_from_secs_f64(self.timeout)
            .with_context(|| format!("--timeout {}", self.timeout))?;
        Ok(o)
    }
}

/// Run the goal; the exit code (0: reached).
pub async fn run(args: &RunArgs) -> anyhow::Result<i32> {
    let opts = args.options()?;
    let goal = opts.goal;
    let report = if args.fused {
        tokio::task::spawn_blocking(move || wmra_sim::fused::run(&opts))
            .await
            .context("the fused run")??
    } else {
        embedded::run(opts).await?
    };
    let o = &report.outcome;
    println!(
        "{} after {} steps ({:.3} s sim, {:.3} s wall, {:.0} steps/s)",
        if o.success { "reached" } else { "FAILED" },
        o.last_step,
        o.t,
        report.wall_seconds,
        o.last_step as f64 / report.wall_seconds.max(1e-9)
    );
    println!(
            "goal [{:.4}, {:.4}, {:.4}] m, tool [{:.6}, {:.6}, {:.6}] m, error {:.3e} m; {} steps recorded",
            goal[0], goal[1], goal[2], report.tool.x, report.tool.y, report.tool.z, report.tool_error, report.recorded_steps
        );
    if let (Some(rtf), Some(lag)) = (o.realtime_factor, o.max_lag) {
        println!(
            "realtime: real-time factor {rtf:.4}, max lag {lag:.4} s{}",
            o.fell_back_at
                .map(|k| format!(", in lockstep from step {k} (max_lag exceeded)"))
                .unwrap_or_default()
        );
    }
    if o.success {
        Ok(0)
    } else {
        eprintln!("error: {}", o.reason);
        Ok(1)
    }
}
