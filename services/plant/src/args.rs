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
}

impl Args {
    /// Build the configuration (reads the files).
    pub fn into_config(self) -> anyhow::Result<Config> {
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
