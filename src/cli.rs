//! Arguments of every `wmra` subcommand and their dispatch.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};

pub use crate::args::ModelArgs;
pub use crate::workspace_cmd::{MapFormat, WorkspaceArgs};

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
    Run(Box<crate::run_cmd::RunArgs>),
    /// Send a goal to a running system (services started separately).
    Goal(crate::goal_cmd::GoalArgs),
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
    Urdf(crate::urdf_cmd::UrdfArgs),
    /// Convert a JSONL record to MCAP (Foxglove, Rerun, ROS tools): joint states, frame
    /// transforms, the scene and the URDF, on sim time.
    Export(crate::export_cmd::ExportArgs),
    /// Build the FMI 2.0 co-simulation units of a model: wmra_plant.fmu (torques in, q, q' and
    /// the tool out) and wmra_closed_loop.fmu (one goal through planner, dynamics and plant).
    Fmu(crate::fmu_cmd::FmuArgs),
    /// Compare two records bit for bit: exit 0 when identical, else the first step and field
    /// that differ, both values, and how many steps differ (exit 1).
    Diff(crate::diff_cmd::DiffArgs),
    /// Measure the model kernels.
    Bench {
        /// What to measure.
        #[command(subcommand)]
        what: crate::bench_cmd::BenchWhat,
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

/// Run a parsed command line. Returns the process exit code.
/// The plant's last line: how the run ended, and the step that took longest in wall time
/// (`longest step K: S s wall`), so that a stalled peer or recorder shows.
pub fn plant_summary(o: &wmra_plant::Outcome) -> String {
    let mut s = format!(
        "plant: {} at step {} (t = {:.6} s)",
        if o.success { "finished" } else { "FAILED" },
        o.last_step,
        o.t
    );
    if let Some((k, wall)) = o.longest_step {
        s.push_str(&format!("; longest step {k}: {wall:.6} s wall"));
    }
    let (n, wall) = o.slow_steps;
    s.push_str(&format!(
        "; {n} steps over {} ms: {wall:.6} s wall",
        wmra_plant::SLOW_STEP.as_millis()
    ));
    if let (Some(rtf), Some(lag)) = (o.realtime_factor, o.max_lag) {
        s.push_str(&format!("; real-time factor {rtf:.4}, max lag {lag:.4} s"));
    }
    s
}

pub async fn dispatch(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        Command::Run(args) => crate::run_cmd::run(&args).await,
        Command::Goal(args) => crate::goal_cmd::run(args).await,
        Command::Urdf(args) => crate::urdf_cmd::run(&args),
        Command::Export(args) => crate::export_cmd::run(&args),
        Command::Fmu(args) => crate::fmu_cmd::run(&args),
        Command::Bench { what } => crate::bench_cmd::run(what, cli.worker_threads).await,
        Command::Plant(args) => {
            let out = wmra_plant::main(args).await?;
            println!("{}", plant_summary(&out));
            if out.success {
                Ok(0)
            } else {
                eprintln!("plant: {}", out.reason);
                Ok(1)
            }
        }
        Command::Planner(args) => wmra_planner::main(args).await.map(|_| 0),
        Command::Planners(args) => {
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
