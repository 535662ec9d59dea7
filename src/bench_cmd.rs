//! `wmra bench ...`: the model kernels, the lockstep bus, fused runs, the soak and the echo
//! peer of the lockstep bench (the measurements live in `wmra-harness`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Subcommand;
use wmra_bus::ZenohArgs;

use crate::args::{f64_in, ModelArgs};

/// `wmra bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// ns per call of inverse dynamics, forward dynamics and an RK4 step, as one JSON object.
    Model {
        /// Model selection.
        #[command(flatten)]
        model: ModelArgs,
        /// Seconds spent on each kernel, (0, 60].
        #[arg(long, default_value_t = 1.0, value_parser = f64_in(0.0, 60.0, true))]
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
        /// Wall seconds of each lockstep window, [0.1, 600].
        #[arg(long, default_value_t = 2.0, value_parser = f64_in(0.1, 600.0, false))]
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
    /// Fused lockstep steps/s (`wmra run --fused`), without a record, with the JSONL record
    /// and with the record and the MCAP file (`--mcap`), as one JSON object.
    Fused {
        /// Sim seconds of each measured motion (1 kHz control), (0, 3600].
        #[arg(long, default_value_t = 10.0, value_parser = f64_in(0.0, 3600.0, true))]
        sim_seconds: f64,
        /// Runs of each kind (the median is reported), 1..=1000.
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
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

/// Run the measurement and print its JSON; the exit code.
pub async fn run(what: BenchWhat, worker_threads: Option<u16>) -> anyhow::Result<i32> {
    let exe = || std::env::current_exe().context("locating the wmra executable");
    let json = match what {
        BenchWhat::Model { model, seconds } => {
            let model = model.load()?;
            serde_json::to_string(&wmra_harness::bench::run(
                &model,
                Duration::from_secs_f64(seconds),
            ))?
        }
        BenchWhat::Lockstep {
            rounds,
            window,
            roundtrips,
            link,
            config,
            against_default,
        } => {
            let plan = wmra_harness::bench::LockstepPlan {
                rounds,
                window: Duration::from_secs_f64(window),
                roundtrips,
                link,
                config,
                worker_threads,
                against_default,
            };
            serde_json::to_string(&wmra_harness::bench::lockstep(&exe()?, &plan).await?)?
        }
        BenchWhat::Fused { sim_seconds, runs } => {
            serde_json::to_string(&wmra_harness::bench::fused(sim_seconds, runs)?)?
        }
        BenchWhat::Soak(args) => {
            serde_json::to_string(&wmra_harness::soak::run(&exe()?, &args).await?)?
        }
        BenchWhat::Pong { zenoh } => {
            wmra_harness::bench::pong(&zenoh).await?;
            return Ok(0);
        }
    };
    println!("{json}");
    Ok(0)
}
