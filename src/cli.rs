//! Arguments of every `wmra` subcommand and their dispatch.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand, ValueEnum};
use wmra_bus::{ServiceParams, ZenohArgs};
use wmra_proto::v1;

pub use crate::args::ModelArgs;
use crate::args::{load_chain, parse_xyz};
pub use crate::workspace_cmd::{MapFormat, WorkspaceArgs};
use wmra_sim::embedded::{self, RunOptions};

/// Default Rerun viewer address for `--connect`.
pub const DEFAULT_VIEWER: &str = "rerun+http://127.0.0.1:9876/proxy";

/// wmra: a robotic arm riding a track on a wheelchair — model, co-simulation over Zenoh,
/// Rerun telemetry. SI units: metres, radians, seconds, N·m, N.
#[derive(Debug, Parser)]
#[command(name = "wmra", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Worker threads of this process's Tokio runtime (default: one per core). A service is
    /// one task loop: 1 keeps a service process to one worker (measured no faster or slower
    /// than two on one host, BENCHMARKS.md).
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=256))]
    pub worker_threads: Option<u16>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run planner, dynamics, plant and bridge in this process over loopback Zenoh and move
    /// the tool from the home pose to a goal; exits 0 once the arm is at rest there.
    Run(Box<RunArgs>),
    /// Send a goal to a running system (services started separately).
    Goal(GoalArgs),
    /// The plant service (RK4 integration, owner of sim time).
    Plant(wmra_plant::Args),
    /// The planner service (IK + joint paths).
    Planner(wmra_planner::Args),
    /// List the planners alive on a run and what each accepts.
    Planners(crate::planners_cmd::PlannersArgs),
    /// The dynamics service (computed-torque control).
    Dynamics(wmra_dynamics::Args),
    /// The bridge service (JSON-lines recorder, Rerun).
    Bridge(wmra_bridge::Args),
    /// Answer JSON lines on stdin (info, fk, ik, inverse_dynamics, forward_dynamics), one per
    /// line, with the model's DOF count of joint entries.
    Model(ModelArgs),
    /// Print the URDF of the model (a straight track and a rail are prismatic joints; a track
    /// with arcs needs --track S).
    Urdf(UrdfArgs),
    /// Compare two records bit for bit: exit 0 when identical, else the first step and field
    /// that differ, both values, and how many steps differ (exit 1).
    Diff(crate::diff_cmd::DiffArgs),
    /// Measure the model kernels.
    Bench {
        /// What to measure.
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// Write the workspace maps (Fig. 4-6) and print their area / volume table.
    Workspace(WorkspaceArgs),
    /// Reproduce the paper: figures 4-12 as PNG/SVG and a page with the numbers.
    Report(crate::report_cmd::ReportArgs),
    /// The run of `wmra run` as four processes under a fault script (kills and restarts,
    /// pauses, dropped, delayed and corrupt messages, by sim step, seeded): the record is
    /// the undisturbed run's.
    Chaos(wmra_harness::chaos::ChaosArgs),
    /// Many fused runs from one TOML file (a base, a grid and/or a list of runs) in parallel:
    /// results.csv and summary.png in --out.
    Sweep(crate::sweep::SweepArgs),
    /// Fuzz every message decoder and validator, the `wmra model` line parser and every TOML
    /// loader with seeded, structure-aware inputs; exit 1 on any panic or hang.
    Fuzz(crate::fuzz::FuzzArgs),

    /// A Zenoh router for runs across machines: serves any number of runs and outlives them
    /// (listens on tcp/0.0.0.0:7447 unless -l or --config say otherwise).
    Router(crate::router_cmd::RouterArgs),
    /// Certificates and configurations for a secured bus (mutual TLS, access control).
    Pki {
        /// What to do.
        #[command(subcommand)]
        what: PkiWhat,
    },
}

/// `wmra pki ...`.
#[derive(Debug, Subcommand)]
pub enum PkiWhat {
    /// Make a CA, one certificate per identity (wmra-router, wmra-plant, wmra-dynamics,
    /// wmra-planner-<name>, wmra-bridge, wmra-operator) and the router's and each client's
    /// Zenoh configuration in DIR. Copy ca.pem and an identity's three files to its machine.
    Init {
        /// The directory to write (created; existing files are refused without --force).
        dir: PathBuf,
        /// A name or IP address the router is reached at (repeatable): every certificate
        /// carries them as subject alternative names, so clients verify the router's name.
        #[arg(long = "host", value_name = "NAME_OR_IP", required = true)]
        hosts: Vec<String>,
        /// A planner name that gets its own identity (repeatable).
        #[arg(long = "planner", value_name = "NAME", default_values_t = vec![wmra_proto::valid::DEFAULT_PLANNER.to_string()])]
        planners: Vec<String>,
        /// Days the certificates are valid (1..=3650).
        #[arg(long, default_value_t = 365)]
        days: u32,
        /// Replace an existing PKI in DIR.
        #[arg(long)]
        force: bool,
    },
}

/// `wmra urdf`.
#[derive(Debug, Clone, clap::Args)]
pub struct UrdfArgs {
    /// Model selection.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Export the chain with its carriage fixed at this arc length of the track, metres (the
    /// only URDF of a track with arcs; any track takes it).
    #[arg(long, value_name = "S")]
    pub track: Option<f64>,
}

/// `wmra bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// ns per call of inverse dynamics, forward dynamics and an RK4 step, as one JSON object.
    Model {
        /// Model selection.
        #[command(flatten)]
        model: ModelArgs,
        /// Seconds spent on each kernel.
        #[arg(long, default_value_t = 1.0)]
        seconds: f64,
    },
    /// Lockstep steps/s with planner, dynamics and plant as three processes, next to the raw
    /// Zenoh round-trip rate of the same payload between two other processes of the run,
    /// measured in alternating rounds (a probe, then a lockstep window between a RESUME and a
    /// PAUSE of the plant), as one JSON object: the medians, the median ratio, each round.
    Lockstep {
        /// Rounds, each a raw probe then a lockstep window.
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
        rounds: u32,
        /// Wall seconds of each lockstep window.
        #[arg(long, default_value_t = 2.0)]
        window: f64,
        /// Raw round trips timed in each round.
        #[arg(long, default_value_t = 5_000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
        roundtrips: u64,
        /// How the processes reach each other.
        #[arg(long, value_enum, default_value_t = wmra_harness::procs::Link::Tcp)]
        link: wmra_harness::procs::Link,
        /// A Zenoh config every process loads (e.g. deploy/same-host.json5: low latency).
        #[arg(long, value_name = "FILE.json5")]
        config: Option<PathBuf>,
        /// Also start the three processes in the default setting (tcp, no config file, default
        /// worker threads) and time a window of theirs right after each round's: `speedup` is
        /// the median of the pairs' ratios.
        #[arg(long)]
        against_default: bool,
    },
    /// Fused lockstep steps/s (`wmra run --fused`), without and with the JSONL record, as one
    /// JSON object.
    Fused {
        /// Sim seconds of each measured motion (1 kHz control).
        #[arg(long, default_value_t = 10.0)]
        sim_seconds: f64,
        /// Runs of each kind (the median is reported).
        #[arg(long, default_value_t = 5)]
        runs: u32,
    },
    /// A long lockstep run (planner, dynamics, plant, recording bridge as processes): memory
    /// of each process when warm and at the end, steps/s over the first and last tenth, one
    /// record line per step; optionally a storm client beside it. One JSON object.
    Soak(wmra_harness::soak::SoakArgs),
    /// (internal) The echo side of the round-trip probe.
    #[command(hide = true)]
    Pong {
        /// Zenoh flags.
        #[command(flatten)]
        zenoh: ZenohArgs,
    },
}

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
    #[arg(long, value_name = "SECONDS")]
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
    fn options(&self) -> anyhow::Result<v1::GoalOptions> {
        let policy = match (self.track_policy, self.track.or(self.rail)) {
            (_, Some(_)) | (TrackPolicyArg::Fixed, None) => v1::TrackPolicy::Fixed,
            (TrackPolicyArg::Nearest, None) => v1::TrackPolicy::Nearest,
            (TrackPolicyArg::Manipulability, None) => v1::TrackPolicy::Manipulability,
        };
        if policy == v1::TrackPolicy::Fixed && self.track.is_none() && self.rail.is_none() {
            bail!("--track-policy fixed needs --track Y_B (metres)");
        }

        if let Some(d) = self.duration {
            if !wmra_proto::check::goal_duration_ok(d) {
                bail!(
                    "--duration {d}: must be in (0, {}] seconds",
                    wmra_proto::check::MAX_GOAL_DURATION
                );
            }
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
    /// Save the Rerun recording to a file.
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default address if no URL is given).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_VIEWER)]
    pub connect: Option<String>,
    /// Spawn a Rerun viewer (needs `rerun` on PATH: pip install rerun-sdk==0.36.3).
    #[arg(long)]
    pub spawn: bool,
    /// Log every Nth plant step to Rerun (default: the bridge's, ~100 Hz of sim time).
    #[arg(long, value_name = "N")]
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
    /// Give up after this many wall-clock seconds.
    #[arg(long, default_value_t = 600.0, value_name = "SECONDS")]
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

/// `wmra goal`.
#[derive(Debug, Clone, clap::Args)]
pub struct GoalArgs {
    /// Tool goal X,Y,Z in metres.
    #[arg(value_name = "X,Y,Z", value_parser = parse_xyz)]
    pub target: [f64; 3],
    /// Goal options.
    #[command(flatten)]
    pub goal_options: GoalOptionArgs,
    /// Goal id (non-zero, unique within the run; default: from the wall clock).
    #[arg(long)]
    pub id: Option<u64>,
    /// Sim time at which the goal takes effect (default: as soon as the plant sees it).
    #[arg(long, value_name = "SECONDS")]
    pub start_time: Option<f64>,
    /// Planner name.
    #[arg(long, default_value = "default")]
    pub planner: String,
    /// Wait for the plant to finish the run (plant started with --stop-at-rest), up to SECONDS.
    #[arg(long, value_name = "SECONDS", num_args = 0..=1, default_missing_value = "600")]
    pub wait: Option<f64>,
    /// Zenoh flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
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
            if n == 0 {
                bail!("--every 0: must be >= 1 (log every Nth step)");
            }
            o.bridge.every = n;
        }
        o.bridge
            .validate(&o.model)
            .context("bridge parameters (--bridge-params, --every)")?;
        o.record = self.record.clone();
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
        if !(self.timeout.is_finite() && self.timeout > 0.0) {
            bail!(
                "--timeout {}: must be a positive number of seconds",
                self.timeout
            );
        }
        o.timeout = Duration::from_secs_f64(self.timeout);
        Ok(o)
    }
}

/// Run a parsed command line. Returns the process exit code.
pub async fn dispatch(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Run(args) => {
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
            if o.success {
                Ok(0)
            } else {
                eprintln!("error: {}", o.reason);
                Ok(1)
            }
        }
        Command::Goal(args) => {
            let options = args.goal_options.options()?;
            let id = args.id.unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_micros() as u64)
                    .unwrap_or(1)
                    .max(1)
            });
            let goal = v1::Goal {
                header: None,
                id,
                target: Some(wmra_proto::check::to_vec3(args.target)),
                duration: args.goal_options.duration,
                planner: args.planner.clone(),
                options: Some(options),
                start_time: args.start_time,
                via: args
                    .goal_options
                    .via
                    .iter()
                    .map(|v| wmra_proto::check::to_vec3(*v))
                    .collect(),
            };
            let wait = match args.wait {
                Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
                Some(s) => bail!("--wait {s}: must be a positive number of seconds"),
                None => None,
            };
            match wmra_sim::goal::send(&args.zenoh, goal, wait).await? {
                wmra_sim::goal::GoalOutcome::Admitted { step } => {
                    println!("goal {id} admitted at step {step}");
                    Ok(0)
                }
                wmra_sim::goal::GoalOutcome::Finished(status) => {
                    println!(
                        "run finished at step {} (t = {:.6} s): {}",
                        status.step, status.t, status.reason
                    );
                    Ok(if status.success { 0 } else { 1 })
                }
            }
        }
        Command::Plant(args) => {
            let out = wmra_plant::main(args).await?;
            if out.success {
                Ok(0)
            } else {
                eprintln!("plant: {}", out.reason);
                Ok(1)
            }
        }
        Command::Planner(args) => wmra_planner::main(args).await.map(|_| 0),
        Command::Planners(args) => {
            if !(args.wait.is_finite() && args.wait > 0.0 && args.wait <= 60.0) {
                bail!("--wait {}: must be in (0, 60] seconds", args.wait);
            }
            let list =
                crate::planners_cmd::list(&args.zenoh, Duration::from_secs_f64(args.wait)).await?;
            if args.json {
                for e in &list {
                    println!("{}", serde_json::to_string(e)?);
                }
            } else {
                print!("{}", crate::planners_cmd::table(&list));
            }
            Ok(0)
        }
        Command::Dynamics(args) => wmra_dynamics::main(args).await.map(|_| 0),
        Command::Bridge(args) => wmra_bridge::main(args).await.map(|_| 0),
        Command::Model(args) => {
            let model = args.load()?;
            let stdin = std::io::stdin();
            crate::model_cmd::serve(&model, stdin.lock(), std::io::stdout().lock())?;
            Ok(0)
        }
        Command::Diff(args) => {
            let (code, text) = crate::diff_cmd::run(&args)?;
            print!("{text}");
            Ok(code)
        }
        Command::Urdf(args) => {
            let model = args.model.load()?;
            print!("{}", wmra_model::urdf::to_urdf(&model, args.track)?);
            Ok(0)
        }
        Command::Bench {
            what: BenchWhat::Model { model, seconds },
        } => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 60.0) {
                bail!("--seconds {seconds}: must be in (0, 60]");
            }
            let model = model.load()?;
            let r = wmra_harness::bench::run(&model, Duration::from_secs_f64(seconds));
            println!("{}", serde_json::to_string(&r)?);
            Ok(0)
        }
        Command::Bench {
            what:
                BenchWhat::Lockstep {
                    rounds,
                    window,
                    roundtrips,
                    link,
                    config,
                    against_default,
                },
        } => {
            if !(window.is_finite() && (0.1..=600.0).contains(&window)) {
                bail!("--window {window}: must be in [0.1, 600] s");
            }
            let exe = std::env::current_exe().context("locating the wmra executable")?;
            let plan = wmra_harness::bench::LockstepPlan {
                rounds,
                window: Duration::from_secs_f64(window),
                roundtrips,
                link,
                config,
                worker_threads: cli.worker_threads,
                against_default,
            };
            let r = wmra_harness::bench::lockstep(&exe, &plan).await?;
            println!("{}", serde_json::to_string(&r)?);
            Ok(0)
        }
        Command::Bench {
            what: BenchWhat::Fused { sim_seconds, runs },
        } => {
            if !(sim_seconds.is_finite() && sim_seconds > 0.0 && sim_seconds <= 3600.0) {
                bail!("--sim-seconds {sim_seconds}: must be in (0, 3600]");
            }
            if !(1..=1000).contains(&runs) {
                bail!("--runs {runs}: must be in 1..=1000");
            }
            let r = wmra_harness::bench::fused(sim_seconds, runs)?;
            println!("{}", serde_json::to_string(&r)?);
            Ok(0)
        }
        Command::Bench {
            what: BenchWhat::Soak(args),
        } => {
            let exe = std::env::current_exe().context("locating the wmra executable")?;
            let r = wmra_harness::soak::run(&exe, &args).await?;
            println!("{}", serde_json::to_string(&r)?);
            Ok(0)
        }
        Command::Bench {
            what: BenchWhat::Pong { zenoh },
        } => {
            wmra_harness::bench::pong(&zenoh).await?;
            Ok(0)
        }
        Command::Workspace(args) => {
            crate::workspace_cmd::run(&args)?;
            Ok(0)
        }
        Command::Report(args) => {
            crate::report_cmd::run(&args).await?;
            Ok(0)
        }
        Command::Chaos(args) => {
            let exe = std::env::current_exe().context("locating the wmra executable")?;
            let r = wmra_harness::chaos::run(&args, &exe).await?;
            for (step, message) in &r.events {
                println!("fault_injected step {step}: {message}");
            }
            println!(
                "{} at step {}: {} driver faults injected ({} not reached), record {}",
                if r.finished.success {
                    "reached"
                } else {
                    "FAILED"
                },
                r.finished.step,
                r.injected.len(),
                r.not_reached.len(),
                args.record.display()
            );
            Ok(if r.finished.success { 0 } else { 1 })
        }
        Command::Sweep(args) => {
            tokio::task::spawn_blocking(move || crate::sweep::run(&args))
                .await
                .context("the sweep")??;
            Ok(0)
        }
        Command::Fuzz(args) => tokio::task::spawn_blocking(move || crate::fuzz::main(&args))
            .await
            .context("the fuzz run")?,

        Command::Router(args) => {
            crate::router_cmd::run(args, wmra_bus::shutdown_signal()).await?;
            Ok(0)
        }
        Command::Pki {
            what:
                PkiWhat::Init {
                    dir,
                    hosts,
                    planners,
                    days,
                    force,
                },
        } => {
            let plan = crate::pki::PkiPlan {
                hosts,
                planners,
                days,
                dir: dir.clone(),
            };
            let files = crate::pki::generate(&plan)?;
            crate::pki::write(&dir, &files, force)?;
            println!(
                "wrote a CA and {} identities to {} (keep ca-key.pem off the hosts)",
                files.iter().filter(|f| f.name.ends_with(".json5")).count(),
                dir.display()
            );
            Ok(0)
        }
    }
}
