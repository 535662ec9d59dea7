//! `wmra sweep FILE.toml [--out DIR] [--jobs N] [--records] [--shard K/N]`: many closed-loop
//! runs from one file, each run fused ([`wmra_sim::fused`]) and so bit-identical to its own
//! `wmra run`, in parallel over the cores (rayon), with a table of results and a summary
//! figure. `wmra sweep merge DIR... --out DIR` joins the shards of one sweep.
//!
//! # The file
//!
//! ```toml
//! [base]                      # the defaults of every run
//! goal = [0.20, 0.30, 0.25]
//! duration = 1.0
//!
//! [grid]                      # each key a list: the runs are the cartesian product
//! goal = [[0.20, 0.30, 0.25], [0.15, 0.25, 0.20]]
//! natural_frequency = [20.0, 30.0]
//!
//! [[run]]                     # and/or an explicit list of overrides
//! payload = 0.0
//! [[run]]
//! payload = 0.2
//! ```
//!
//! The keys, each valid in `[base]`, in `[grid]` (as a list) and in `[[run]]`, and the `wmra
//! run` flag each one stands for:
//!
//! | key | meaning | `wmra run` |
//! |---|---|---|
//! | `goal` | tool goal [x, y, z], m, within ±100 m (required somewhere) | `--goal X,Y,Z` |
//! | `duration` | motion duration, (0, 3600] s; omitted: the planner's | `--duration` |
//! | `via` | list of tool via points [x, y, z], m (≤ 64) | `--via` (repeated) |
//! | `path` | `"cubic"` or `"quintic"` | `--path` |
//! | `track_policy` | `"nearest"`, `"fixed"`, `"manipulability"`; omitted: `fixed` when `track_position` is set, else `nearest` | `--track-policy` |
//! | `track_position` | y_b (or s on a `[track]`) of the `fixed` policy, m (ignored by the others) | `--track` |
//! | `rail_position` | z_b on a model with a `[rail]`, m (omitted: the planner's choice) | `--rail` |
//! | `ignore_limits` | solve and simulate without limits | `--ignore-limits` |
//! | `timing` | `"velocity"` or `"torque"` (goals without a duration) | `--planner-params` `timing` |
//! | `natural_frequency` | critically damped gains w, (0, 10⁴] rad/s: kp = w², kd = 2w | `--dynamics-params` `kp`, `kd` |
//! | `kp`, `kd` | gains, one per coordinate (4), finite, ≥ 0 | `--dynamics-params` `kp`, `kd` |
//! | `dt` | control period, (0, 0.1] s | `--dt` |
//! | `substeps` | RK4 sub-steps, 1..=1000 | `--substeps` |
//! | `max_steps` | safety bound on the steps of a run, ≥ 1 | `--plant-params` `max_steps` |
//! | `payload` | point mass at the tool, [0, 100] kg | `--model` with `[bodies.payload]` |
//! | `model` | model file, relative to the sweep file's folder | `--model` |
//!
//! `payload = m` replaces the model's `bodies.payload` by a point mass of m kg at the tool
//! point (frame 4's origin, a3 along x3 of the forearm); the model lumps it into the
//! forearm's body by the parallel-axis theorem in the forearm's own frame. `payload = 0`
//! removes any payload; no `payload` key keeps the model file's.
//!
//! Layers apply in order `[base]` → the grid point → the `[[run]]` entry, each key of a later
//! layer replacing the earlier value. `natural_frequency` replaces kp and kd set earlier; `kp`
//! or `kd` replace an earlier `natural_frequency` (the other gain keeps its w-derived value).
//! One key (the three gain keys count as one) is swept by `[grid]` or by `[[run]]`, not both.
//!
//! **Run order.** The grid's keys nest in the table's key order above, whatever their order in
//! the file — the first key slowest, the last fastest — and the `[[run]]` list is innermost:
//! run index (0-based) = grid point index × (number of `[[run]]` entries, or 1) + entry index.
//!
//! **Validation.** Unknown keys, wrong types, values out of the bounds above, an empty grid
//! list, a model file that does not load, a key in both `[grid]` and `[[run]]`, and a run
//! without a goal are errors before anything runs, naming the key, the first run using the
//! value and where it is written. Combinations judged per run (an unreachable goal, `fixed`
//! without `track_position`, a plan outside the limits, an integration failure) make that
//! run's row fail (`success = false` and the reason); the sweep goes on.
//!
//! # Outputs in `--out DIR`
//!
//! - `results.csv`: one row per run, in run order: `index`, the value of each swept key
//!   (`goal` → `goal_x,goal_y,goal_z`; `kp`/`kd` → one column per coordinate; unset: empty),
//!   `success`, `reason` (quoted), `steps` (integration steps), `final_error_m` (tool to
//!   goal), `settle_s` (from the end of the planned motion to the first step from which every
//!   |qd_i| ≤ the plant's `rest_velocity` up to the end of the run; empty when there is no plan
//!   or the arm is not at rest at the end), `peak_tau_theta{1,2,3}_nm`, `peak_f_y_b_n` (largest
//!   recorded |tau_i|, the command; the fourth is the force along the track, y_b or s), and
//!   `peak_f_z_b_n` (the rail's force) when a run's model has a `[rail]`, `energy_j` (Σ over integrated steps k of
//!   Σ_i |tau_i qd_i| dt: the work of the four actuators, counted positive whether they drive
//!   or brake), `motion_s` (planned motion duration), `wall_ms` (this run's wall time).
//! - `summary.png`: final error (log), peak |tau| over the effort limit, settle time, against
//!   the run index; failed runs in red.
//! - `summary.json`: the printed summary (runs, succeeded, failed, steps, seconds, runs/s,
//!   steps/s, µs/step; the rates over the parallel phase only).
//! - `runs/<index>.jsonl` with `--records`: each started run's record, byte-identical to
//!   `wmra run --record` with the same options.
//!
//! # Shards: `--shard K/N` and `wmra sweep merge`
//!
//! `--shard K/N` runs only the runs whose index i has `i % N == K` (0 ≤ K < N) and writes a
//! shard folder ([`shard`]: its rows with their global indices, `shard.json` last) instead
//! of the outputs above; `--records` names each record by its global index. `wmra sweep
//! merge DIR... --out DIR` checks that the folders are the N shards of one sweep, each once
//! ([`merge`]), and writes `results.csv`, `summary.png` and `summary.json` with the writers
//! of the unsharded sweep: the same bytes but for the wall-clock fields. Records stay in the
//! shards' `runs/` folders. A sweep file named `merge` is given as `./merge`.
//!
//! Modules: `spec.rs` the file; `cells.rs` the CSV cells of each kind of value; `exec.rs` one
//! run and its measurements; `output.rs` the CSV and the figure; `shard.rs` the shard rule and
//! folder; `merge.rs` the merge; `digest.rs` SHA-256.

mod cells;
mod digest;
pub mod exec;
pub mod merge;
pub mod output;
pub mod shard;
pub mod spec;

use std::io::{BufWriter, IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use exec::{run_one, Row};
pub use merge::MergeArgs;
pub use shard::Shard;
pub use spec::{RunSpec, SpecError, Sweep};

/// `wmra sweep`.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    /// `merge`: join shard folders (instead of running a file).
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The sweep file (TOML: a base table, a grid table and/or run tables; see
    /// examples/sweep.toml).
    #[arg(value_name = "FILE.toml", required = true)]
    pub file: Option<PathBuf>,
    /// Output folder (created if missing): results.csv, summary.png, summary.json, runs/.
    #[arg(long, value_name = "DIR", default_value = "sweep-out")]
    pub out: PathBuf,
    /// Runs at a time (default: one per core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Also write each run's JSONL record to DIR/runs/INDEX.jsonl.
    #[arg(long)]
    pub records: bool,
    /// Run only shard K of N: the runs whose index i has i % N == K (0 <= K < N); --out
    /// becomes a shard folder (rows.jsonl, results.csv, summary.json, shard.json) for
    /// `wmra sweep merge`.
    #[arg(long, value_name = "K/N", value_parser = Shard::parse)]
    pub shard: Option<Shard>,
}

/// The subcommands of `wmra sweep`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SweepCommand {
    /// Join the shard folders of one sweep (each `wmra sweep FILE --shard K/N --out DIR`)
    /// into results.csv, summary.json and summary.png in --out; refuses missing, doubled or
    /// foreign shards, naming the runs.
    Merge(MergeArgs),
}

/// The end-of-sweep figures (also `summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// Runs.
    pub runs: usize,
    /// Runs that reached their goal.
    pub succeeded: usize,
    /// The others.
    pub failed: usize,
    /// Integration steps of all runs.
    pub steps: u64,
    /// Worker threads.
    pub jobs: usize,
    /// Wall seconds of the parallel phase (the runs and their records).
    pub seconds: f64,
    /// Runs per wall second.
    pub runs_per_s: f64,
    /// Steps per wall second.
    pub steps_per_s: f64,
    /// Wall µs per step (all threads together).
    pub us_per_step: f64,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} runs: {} succeeded, {} failed; {} steps in {:.3} s on {} threads: {:.0} runs/s, {:.0} steps/s, {:.3} µs/step",
            self.runs,
            self.succeeded,
            self.failed,
            self.steps,
            self.seconds,
            self.jobs,
            self.runs_per_s,
            self.steps_per_s,
            self.us_per_step
        )
    }
}

/// Progress on stderr: a bar on a terminal, nothing otherwise.
fn progress_bar(len: usize) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let pb = ProgressBar::with_draw_target(Some(len as u64), target);
    if let Ok(style) = ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} runs ({per_sec}, eta {eta})",
    ) {
        pb.set_style(style);
    }
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// Run every run of `sweep` on `jobs` threads (records into `records` when given), in run
/// order.
pub fn run_all(
    sweep: &Sweep,
    jobs: usize,
    records: Option<&Path>,
    progress: &ProgressBar,
) -> anyhow::Result<Vec<Row>> {
    let all: Vec<&RunSpec> = sweep.runs.iter().collect();
    run_specs(&all, jobs, records, progress)
}

/// Run `specs` on `jobs` threads (records into `records` when given, named by each run's
/// index), in the order given.
pub fn run_specs(
    specs: &[&RunSpec],
    jobs: usize,
    records: Option<&Path>,
    progress: &ProgressBar,
) -> anyhow::Result<Vec<Row>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .thread_name(|i| format!("sweep-{i}"))
        .build()
        .context("starting the sweep's threads")?;
    pool.install(|| {
        specs
            .par_iter()
            .map(|spec| {
                let started = Instant::now();
                let row = match (exec::options(spec), records) {
                    (Err(why), _) => {
                        Row::failed(spec.index, why, started.elapsed().as_secs_f64() * 1e3)
                    }
                    (Ok(opts), Some(dir)) => {
                        // Only a run that starts has a record.
                        let path = dir.join(format!("{}.jsonl", spec.index));
                        let f = std::fs::File::create(&path)
                            .with_context(|| format!("creating {}", path.display()))?;
                        let mut w = BufWriter::with_capacity(1 << 16, f);
                        exec::run_options(spec.index, &opts, Some(&mut w), started)
                            .and_then(|r| w.flush().map(|_| r))
                            .with_context(|| format!("writing {}", path.display()))?
                    }
                    (Ok(opts), None) => exec::run_options(spec.index, &opts, None, started)
                        .context("a run without a record")?,
                };
                progress.inc(1);
                Ok(row)
            })
            .collect::<anyhow::Result<Vec<Row>>>()
    })
}

/// The summary of `rows`, run on `jobs` threads in `seconds` of parallel phase.
pub fn summarize(rows: &[Row], jobs: usize, seconds: f64) -> Summary {
    let succeeded = rows.iter().filter(|r| r.success).count();
    let steps: u64 = rows.iter().filter_map(|r| r.steps).sum();
    Summary {
        runs: rows.len(),
        succeeded,
        failed: rows.len() - succeeded,
        steps,
        jobs,
        seconds,
        runs_per_s: rows.len() as f64 / seconds,
        steps_per_s: steps as f64 / seconds,
        us_per_step: if steps > 0 {
            seconds * 1e6 / steps as f64
        } else {
            0.0
        },
    }
}

/// Write a whole sweep's `results.csv`, `summary.png` (titled after `file`, the sweep file as
/// given) and `summary.json` into `out`: the one writer of `wmra sweep` and `wmra sweep
/// merge`. Returns the paths written, for the closing line.
pub fn write_outputs<P: AsRef<[String]>>(
    out: &Path,
    file: &str,
    summary: &Summary,
    header: &str,
    dof: usize,
    params: impl IntoIterator<Item = P>,
    rows: &[Row],
) -> anyhow::Result<String> {
    let csv = out.join("results.csv");
    let f = std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?;
    output::write_table(
        &mut BufWriter::new(f),
        header,
        dof,
        params.into_iter().zip(rows),
    )
    .with_context(|| format!("writing {}", csv.display()))?;
    let png = out.join("summary.png");
    let title = format!("{file}: {} runs, {} failed", summary.runs, summary.failed);
    output::write_figure(&png, &title, rows)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("drawing {}", png.display()))?;
    let json = out.join("summary.json");
    std::fs::write(&json, serde_json::to_string_pretty(summary)? + "\n")
        .with_context(|| format!("writing {}", json.display()))?;
    Ok(format!(
        "{}, {}, {}",
        csv.display(),
        png.display(),
        json.display()
    ))
}

/// `wmra sweep`: load, run, write the outputs (or the shard folder), print the summary; or
/// `wmra sweep merge`. Failing runs are rows; an invalid file or an I/O failure is the error.
pub fn run(args: &SweepArgs) -> anyhow::Result<Summary> {
    if let Some(SweepCommand::Merge(m)) = &args.command {
        return merge::run(m);
    }
    let file = args
        .file
        .as_deref()
        .context("a sweep file (FILE.toml) is required")?;
    let sweep = Sweep::load(file).with_context(|| format!("{}", file.display()))?;
    let jobs = match args.jobs {
        Some(0) => bail!("--jobs 0: must be >= 1"),
        Some(n) if n > 1024 => bail!("--jobs {n}: must be <= 1024"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    if args.shard.is_some() {
        // Until this run writes its own, the folder is not a finished shard.
        shard::clear_manifest(&args.out)?;
    }
    let records = if args.records {
        let dir = args.out.join("runs");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Some(dir)
    } else {
        None
    };

    let specs: Vec<&RunSpec> = match args.shard {
        Some(s) => sweep.runs.iter().filter(|r| s.holds(r.index)).collect(),
        None => sweep.runs.iter().collect(),
    };
    let pb = progress_bar(specs.len());
    let started = Instant::now();
    let rows = run_specs(&specs, jobs, records.as_deref(), &pb)?;
    let seconds = started.elapsed().as_secs_f64().max(1e-9);
    pb.finish_and_clear();
    let summary = summarize(&rows, jobs, seconds);

    let dof = output::dof_of(&sweep.runs);
    let header = output::header(&sweep.swept, dof);
    let params = || specs.iter().map(|s| output::params(s, &sweep.swept));
    let records_note = match &records {
        Some(d) => format!(", records in {}", d.display()),
        None => String::new(),
    };
    match args.shard {
        None => {
            let written = write_outputs(
                &args.out,
                &file.display().to_string(),
                &summary,
                &header,
                dof,
                params(),
                &rows,
            )?;
            println!("{summary}");
            println!("results: {written}{records_note}");
        }
        Some(s) => {
            let id = shard::identity(file, &sweep, header.clone(), dof)?;
            let params: Vec<Vec<String>> = params().collect();
            let rows_path = shard::write_rows(&args.out, &params, &rows)?;
            let csv = args.out.join("results.csv");
            let f = std::fs::File::create(&csv)
                .with_context(|| format!("creating {}", csv.display()))?;
            output::write_table(
                &mut BufWriter::new(f),
                &header,
                dof,
                params.iter().zip(&rows),
            )
            .with_context(|| format!("writing {}", csv.display()))?;
            let json = args.out.join("summary.json");
            std::fs::write(&json, serde_json::to_string_pretty(&summary)? + "\n")
                .with_context(|| format!("writing {}", json.display()))?;
            let manifest = shard::Manifest {
                format: shard::FORMAT.into(),
                wmra: env!("CARGO_PKG_VERSION").into(),
                sweep: id,
                shard: s.index,
                shards: s.count,
                rule: shard::RULE.into(),
                indices: shard::Indices {
                    from: s.index,
                    step: s.count,
                    count: rows.len(),
                },
                records: records.is_some(),
                summary: summary.clone(),
            };
            let m = shard::write_manifest(&args.out, &manifest)?;
            println!("{summary}");
            println!(
                "shard {s}: {} of {} runs: {}, {}, {}, {}{records_note}",
                rows.len(),
                sweep.runs.len(),
                rows_path.display(),
                csv.display(),
                json.display(),
                m.display()
            );
        }
    }
    Ok(summary)
}
