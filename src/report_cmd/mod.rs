//! `wmra report --out DIR`: reproduce the paper's figures 4-12 and the numbers behind its claims.
//!
//! This module gathers the data — the workspace maps, the checks of Pos1/Pos2 (eq. 35-36)
//! against Table 2, the plans, the co-simulation runs (all four services in this process, as
//! `wmra run`), the track-vs-fixed-base torque comparison — and hands it to the pure
//! `wmra-report` crate, which draws the figures and writes `report.md` and `numbers.json`.
//!
//! The paper's example cannot run under its own limits (Pos1 needs theta3 = 0 < 10°), so two
//! motions to Pos2 are shown: `paper` reproduces the paper's figure with every limit off (IK,
//! planner, and the plant's end stops: `Model::without_limits`) from Pos1's pose
//! q = [0, 0, 0, 0]; `limits` runs under Table 2 from the in-limit pose nearest to Pos1's
//! solution, to the middle of the only track interval from which Pos2 is reachable in limits.

//!
//! - `scenarios.rs`: the Pos1/Pos2 checks, the two motions to Pos2 (planned, with inverse
//!   dynamics along them) and the track-vs-fixed-base comparison.
//! - `sim.rs`: one co-simulation run of a motion, read back from its record.

mod future;
mod scenarios;
mod sim;

use std::io::IsTerminal as _;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use wmra_model::workspace::{self, WorkspaceSettings};
use wmra_model::NDOF;
use wmra_report::{Param, Report, Scenario};

use crate::args::ModelArgs;
use scenarios::{comparison, limits_setup, paper_setup, planned_trace, point_check};
use sim::simulate;

/// The paper's eq. 35: Pos1 = [31, 0, 10] cm.
pub const POS1: [f64; 3] = [0.31, 0.0, 0.10];
/// The paper's eq. 36: Pos2 = [25.1, 64.5, 17.5] cm.
pub const POS2: [f64; 3] = [0.251, 0.645, 0.175];

/// Tool start of the track-vs-fixed-base task, m: in front of the arm at y = 0, 30 cm up.
pub const COMPARE_FROM: [f64; 3] = [0.12, 0.0, 0.30];
/// Tool goal of the task, m: the same height and distance from the chair's side, 20 cm further
/// along the track — reachable from the fixed base too.
pub const COMPARE_TO: [f64; 3] = [0.12, 0.20, 0.30];

/// Arguments of `wmra report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Output folder (created if missing): figures (PNG, SVG), report.md, numbers.json and the
    /// co-simulation records.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Model selection.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Duration of the Pos1 → Pos2 motion, s (the paper gives none).
    #[arg(long, value_name = "SECONDS", default_value_t = 5.0)]
    pub duration: f64,
    /// Duration of the track-vs-fixed-base task, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
    pub compare_duration: f64,
    /// Plant control period, s (also the sampling of the planned paths).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.001)]
    pub dt: f64,
    /// Side of the workspace measuring cells, m.
    #[arg(long, value_name = "M", default_value_t = 0.005)]
    pub cell: f64,
    /// Side of the measuring cubes of the track round the chair and the rail (Fig. 13), m.
    #[arg(long, value_name = "M", default_value_t = 0.01)]
    pub chain_cell: f64,
    /// Skip the co-simulation runs (plans and inverse dynamics only).
    #[arg(long)]
    pub no_sim: bool,
    /// Give up on a co-simulation run after this many wall-clock seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 600.0)]
    pub timeout: f64,
}

impl ReportArgs {
    fn validate(&self) -> anyhow::Result<()> {
        for (flag, v, hi) in [
            ("--duration", self.duration, 3600.0),
            ("--compare-duration", self.compare_duration, 3600.0),
            ("--timeout", self.timeout, 86400.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                bail!("{flag} {v}: must be in (0, {hi}] seconds");
            }
        }
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.1) {
            bail!("--dt {}: must be in (0, 0.1] seconds", self.dt);
        }
        if self.duration / self.dt > 1e7 || self.compare_duration / self.dt > 1e7 {
            bail!("--duration / --dt: at most 10^7 steps");
        }
        if !(self.cell.is_finite() && (1e-3..=0.1).contains(&self.cell)) {
            bail!("--cell {}: must be in [0.001, 0.1] metres", self.cell);
        }
        if !(self.chain_cell.is_finite() && (5e-3..=0.1).contains(&self.chain_cell)) {
            bail!(
                "--chain-cell {}: must be in [0.005, 0.1] metres",
                self.chain_cell
            );
        }
        Ok(())
    }

    /// The command line that reproduces this report.
    fn command(&self) -> String {
        let mut c = format!("wmra report --out {}", self.out.display());
        if let Some(p) = &self.model.config {
            c += &format!(" --config {}", p.display());
        }
        let d = ReportArgs {
            out: PathBuf::new(),
            model: ModelArgs { config: None },
            duration: 5.0,
            compare_duration: 2.0,
            dt: 0.001,
            cell: 0.005,
            chain_cell: 0.01,
            no_sim: false,
            timeout: 600.0,
        };
        for (flag, v, default) in [
            ("--duration", self.duration, d.duration),
            (
                "--compare-duration",
                self.compare_duration,
                d.compare_duration,
            ),
            ("--dt", self.dt, d.dt),
            ("--cell", self.cell, d.cell),
            ("--chain-cell", self.chain_cell, d.chain_cell),
        ] {
            if v != default {
                c += &format!(" {flag} {v}");
            }
        }
        if self.no_sim {
            c += " --no-sim";
        }
        c
    }
}

/// Progress on stderr: a bar on a terminal, nothing otherwise.
fn progress_bar() -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let pb = ProgressBar::with_draw_target(Some(0), target);
    if let Ok(style) =
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
    {
        pb.set_style(style);
    }
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// Write the report.
pub async fn run(args: &ReportArgs) -> anyhow::Result<()> {
    args.validate()?;
    // The paper's sections (Fig. 4-12) are of the file's arm on the paper's straight track;
    // a file with a `[track]` (and a `[rail]`) adds its own row to the Fig. 13 section.
    let chain = args.model.load()?;
    let model = chain.model().clone();
    let model_source = match &args.model.config {
        Some(p) if chain.is_straight() => format!("`{}`", p.display()),
        Some(p) => format!(
            "`{}` (its arm; Fig. 4-12 put it on the paper's straight track, its own track is a row of the Fig. 13 table)",
            p.display()
        ),
        None => "default (Table 2 geometry and limits, our inertial estimates)".to_string(),
    };
    let out = args.out.clone();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;

    let pb = progress_bar();
    let sims = if args.no_sim { 0 } else { 3 };
    pb.set_length(5 + sims);

    pb.set_message("workspace maps (Fig. 4-6)");
    // Track positions every 2 cm for the point clouds (the measures do not depend on it).
    let settings = WorkspaceSettings {
        cell: args.cell,
        track_samples: 28,
        ..WorkspaceSettings::default()
    };
    let maps = {
        let m = model.clone();
        tokio::task::spawn_blocking(move || workspace::maps(&m, &settings))
            .await
            .context("workspace task")?
    };
    pb.inc(1);

    pb.set_message("Pos1, Pos2 against Table 2; plans");
    let checks = [("Pos1", POS1), ("Pos2", POS2)]
        .into_iter()
        .map(|(name, p)| point_check(&model, name, p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut setups = Vec::new();
    let mut notes = Vec::new();
    match paper_setup(&model, args) {
        Ok(s) => setups.push(s),
        Err(e) => notes.push(format!("No run of the paper's example: {e:#}.")),
    }
    match limits_setup(&model, args, &checks) {
        Ok(s) => setups.push(s),
        Err(e) => notes.push(format!("No run within the limits: {e:#}.")),
    }
    pb.inc(1);

    let mut scenarios = Vec::new();
    for setup in setups {
        let planned = planned_trace(&setup.model, &setup.plan.trajectory, args.dt, args.duration);
        let simulated = if args.no_sim {
            None
        } else {
            pb.set_message(format!("co-simulation: {}", setup.title));
            let sim = simulate(&setup, args, &out).await?;
            pb.inc(1);
            Some(sim)
        };
        scenarios.push(Scenario {
            key: setup.key.to_string(),
            title: setup.title.to_string(),
            description: setup.description.clone(),
            limits: setup.limits,
            start_q: setup.start_q,
            target_q: scenarios::v4(&setup.plan.target_q),
            duration: args.duration,
            planned,
            simulated,
        });
    }

    pb.set_message("arm torques: track vs fixed base");
    let comparison = match comparison(&model, args) {
        Ok(c) => Some(c),
        Err(e) => {
            notes.push(format!("No track-vs-fixed-base comparison: {e:#}."));
            None
        }
    };
    pb.inc(1);

    pb.set_message("the track round the chair and the rail (Fig. 13)");
    let future = {
        let m = model.clone();
        let cell = args.chain_cell;
        let own = (!chain.is_straight()).then(|| chain.clone());
        tokio::task::spawn_blocking(move || future::workspace(&m, own.as_ref(), cell))
            .await
            .context("chain workspace task")?
    };
    pb.inc(1);
    let future = match future {
        Ok(mut f) => {
            if !args.no_sim {
                pb.set_message("co-simulation: round the front-right corner");
                f.corner = Some(future::corner_run(&model, args, &out).await?);
                pb.inc(1);
            }
            Some(f)
        }
        Err(e) => {
            notes.push(format!("No future-work section: {e:#}."));
            None
        }
    };

    notes.extend([
        format!(
            "The paper gives no duration for its example; we use {:.2} s (`--duration`) and the \
             paper's rest-to-rest cubic (eq. 20-26) in joint space.",
            args.duration
        ),
        "The paper gives no track position for Pos2 and no masses or inertias: the track \
         position is chosen as stated per run, the inertial parameters are our estimates \
         (docs/model.md), so the torque values are this model's, not the paper's (whose Fig. 12 \
         gives no numbers we could compare with)."
            .to_string(),
        "The IK uses the corrected eq. 13 (docs/paper-map.md): with the printed sign the tool \
         would miss the target."
            .to_string(),
    ]);

    let parameters = parameters(args, &settings);
    let report = Report {
        model: model.clone(),
        model_source,
        command: args.command(),
        parameters,
        workspace: wmra_report::Workspace { maps, settings },
        checks,
        scenarios,
        comparison,
        notes,
        future,
    };
    pb.inc_length(wmra_report::steps(&report) as u64);
    let written = {
        let pb = pb.clone();
        let out = out.clone();
        tokio::task::spawn_blocking(move || {
            wmra_report::write(&out, &report, &mut |step: &str| {
                pb.set_message(format!("wrote {step}"));
                pb.inc(1);
            })
        })
        .await
        .context("report task")??
    };
    pb.finish_and_clear();

    let n = &written.numbers;
    println!(
        "wrote {} files to {} (page: {})",
        written.files.len(),
        out.display(),
        out.join(wmra_report::PAGE).display()
    );
    println!(
        "workspace: fixed base {:.5} m^3, with the track {:.5} m^3, ratio {:.2}",
        n.workspace.full_fixed_base_m3, n.workspace.full_m3, n.workspace.volume_ratio
    );
    for r in &n.runs {
        println!(
            "{}: planned peak |tau| = [{:.4}, {:.4}, {:.4}] N·m, |F4| = {:.3} N{}",
            r.key,
            r.planned.peak_abs[0],
            r.planned.peak_abs[1],
            r.planned.peak_abs[2],
            r.planned.peak_abs[3],
            r.simulated
                .as_ref()
                .map(|s| format!(
                    "; commanded [{:.4}, {:.4}, {:.4}] N·m, {:.3} N",
                    s.commanded.peak_abs[0],
                    s.commanded.peak_abs[1],
                    s.commanded.peak_abs[2],
                    s.commanded.peak_abs[3]
                ))
                .unwrap_or_default()
        );
    }
    if let Some(f) = &n.future {
        let vols: Vec<String> = f
            .rows
            .iter()
            .map(|r| format!("{} {:.4}", r.key, r.volume_m3))
            .collect();
        println!(
            "round the chair ({} mm cubes), m^3: {}",
            f.cell_m * 1e3,
            vols.join(", ")
        );
        if let (Some(e), Some([s0, s1])) = (f.corner_final_error_m, f.corner_s) {
            println!(
                "run round the front-right corner: s {s0:.3} -> {s1:.3} m, final tool error {:.3} mm",
                e * 1e3
            );
        }
    }
    if let Some(c) = &n.comparison {
        println!(
            "arm torques, track moving / fixed base: peak ratio {:.3}; carriage motion adds at most {:.2} % of the peak",
            c.peak_arm_ratio,
            c.carriage_motion_share * 100.0
        );
    }
    Ok(())
}

fn parameters(args: &ReportArgs, ws: &WorkspaceSettings) -> Vec<Param> {
    let plant = wmra_plant::Params::default();
    let dynp = wmra_dynamics::Params::default();
    let planner = wmra_planner::Params::default();
    let g = dynp.gains();
    let (kp, kd): (Vec<f64>, Vec<f64>) = (0..NDOF).map(|i| (g.kp[i], g.kd[i])).unzip();
    let same = |v: &[f64]| v.iter().all(|x| *x == v[0]);
    let gains = if same(&kp) && same(&kd) {
        format!("Kp = {} s⁻², Kd = {} s⁻¹", kp[0], kd[0])
    } else {
        format!("Kp = {kp:?} s⁻², Kd = {kd:?} s⁻¹")
    };
    vec![
        Param::new(
            "Pos1 → Pos2 duration",
            format!("{} s", args.duration),
            "ours: the paper gives none (`--duration`)",
        ),
        Param::new(
            "path",
            "cubic, rest to rest",
            "eq. 20-26 in joint space (planner)",
        ),
        Param::new(
            "plant period",
            format!("{} s, {} RK4 sub-step(s)", args.dt, plant.substeps),
            "lockstep co-simulation (`--dt`)",
        ),
        Param::new(
            "controller",
            gains,
            "computed torque: inverse dynamics along the plan + feedback",
        ),
        Param::new(
            "planner duration safety",
            format!("{}", planner.duration_safety),
            "unused here: every goal gives its duration",
        ),
        Param::new(
            "track-vs-fixed task duration",
            format!("{} s", args.compare_duration),
            "`--compare-duration`",
        ),
        Param::new(
            "workspace",
            format!(
                "{} samples per joint, {} track positions, {} mm cells",
                ws.joint_samples,
                ws.track_samples,
                ws.cell * 1e3
            ),
            "point clouds from the joint grid; measures by grid membership (`--cell`)",
        ),
    ]
}
