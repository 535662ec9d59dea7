//! The plant's command line ([`Args`]) and its program ([`main`]).

use wmra_bus::ServiceArgs;

use crate::{run, ClockModeParam, Config, Outcome, Params, StartParam};

/// CLI arguments of the plant (also `wmra plant`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags, model, parameter file (see `Params`), instance name (default `main`).
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Control period, seconds.
    #[arg(long)]
    pub dt: Option<f64>,
    /// RK4 sub-steps per control period.
    #[arg(long)]
    pub substeps: Option<u32>,
    /// Clock mode.
    #[arg(long, value_enum)]
    pub clock: Option<ClockModeParam>,
    /// When to start stepping.
    #[arg(long, value_enum)]
    pub start: Option<StartParam>,
    /// Finish the run once the goals are reached and the arm is at rest.
    #[arg(long)]
    pub stop_at_rest: bool,
    /// Also wait for this service (e.g. `bridge`) before stepping (repeatable).
    #[arg(long, value_name = "SERVICE")]
    pub wait_for: Vec<String>,
    /// Override `planner_timeout`, s.
    #[arg(long, value_name = "SECONDS")]
    pub planner_timeout: Option<f64>,
    /// Write checkpoints into DIR (every `checkpoint_every` steps, default 1000, and at every
    /// admission).
    #[arg(long, value_name = "DIR", conflicts_with = "resume")]
    pub checkpoint: Option<std::path::PathBuf>,
    /// Continue the run from DIR's checkpoint (a new run when there is none), and keep
    /// writing checkpoints there.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<std::path::PathBuf>,
    /// Override `checkpoint_every`, steps.
    #[arg(long, value_name = "STEPS")]
    pub checkpoint_every: Option<u64>,
    /// A fault script (`wmra_plant::faults`): the plant injects its drops and delays.
    #[arg(long, value_name = "FILE.toml")]
    pub faults: Option<std::path::PathBuf>,
}

impl Args {
    /// Build the configuration (reads the files).
    pub fn into_config(self) -> anyhow::Result<Config> {
        let faults = match &self.faults {
            Some(path) => crate::faults::FaultScript::load(path)?.plant_side(),
            None => Vec::new(),
        };
        self.service.load("main", |p: &mut Params| {
            if let Some(dt) = self.dt {
                p.dt = dt;
            }
            if let Some(n) = self.substeps {
                p.substeps = n;
            }
            if let Some(c) = self.clock {
                p.mode = c;
            }
            if let Some(s) = self.start {
                p.start = s;
            }
            if self.stop_at_rest {
                p.stop_at_rest = true;
            }
            if let Some(t) = self.planner_timeout {
                p.planner_timeout = t;
            }
            p.wait_for.extend(self.wait_for);
            if let Some(d) = self.checkpoint {
                p.checkpoint_dir = Some(d);
            }
            if let Some(d) = self.resume {
                p.checkpoint_dir = Some(d);
                p.resume = true;
            }
            if let Some(n) = self.checkpoint_every {
                p.checkpoint_every = n;
            }
            p.faults = faults;
        })
    }
}

/// The plant as a program: open the session from the flags and run until Ctrl-C / SIGTERM or
/// the end of the run.
pub async fn main(args: Args) -> anyhow::Result<Outcome> {
    let zenoh = args.service.zenoh.clone();
    let cfg = args.into_config()?;
    wmra_bus::serve(&zenoh, |s| async move {
        run(&s, cfg, wmra_bus::shutdown_signal()).await
    })
    .await
}
