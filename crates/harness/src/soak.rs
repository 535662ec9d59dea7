//! `wmra bench soak`: a long lockstep run across processes — planner, dynamics, plant and a
//! recording bridge, peers on loopback (as `wmra bench lockstep`) — for `--steps` plant steps
//! (the plant's `max_steps`, the goal a motion at the start). It samples each process's
//! resident memory (`/proc/<pid>/status` VmRSS) once the run is warm and at its end, the step
//! rate over the first and the last tenth of the run (from the lines the bridge writes), and
//! checks that the record has one line per step, 0 through the last. With `--storm` a storm
//! client ([`crate::storm`]) runs beside it the whole time; its counts and the refusals the
//! Events reported are in the report.

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use wmra_proto::v1;

use crate::procs::{Mesh, Proc};
use crate::storm::{self, Kinds, StormCounts, StormStop};

/// Arguments of `wmra bench soak`.
#[derive(Debug, Clone, clap::Args)]
pub struct SoakArgs {
    /// Plant steps (1 kHz: 1000 per sim second).
    #[arg(long, default_value_t = 1_000_000)]
    pub steps: u64,
    /// Run a storm client beside the run.
    #[arg(long, value_enum)]
    pub storm: Option<Kinds>,
    /// Storm messages per second.
    #[arg(long, default_value_t = 1000.0)]
    pub storm_rate: f64,
    /// Keep the record and the logs here (default: a temporary folder, removed).
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Wall-clock bound on the whole run, s.
    #[arg(long, default_value_t = 3600.0)]
    pub timeout: f64,
}

/// Resident memory of one process.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Rss {
    /// `wmra <subcommand>`.
    pub process: String,
    /// Once the run is warm (after the first tenth), kB.
    pub start_kb: u64,
    /// At the end of the run, kB.
    pub end_kb: u64,
}

/// What a soak measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SoakReport {
    /// Plant steps (the FINISHED step).
    pub steps: u64,
    /// Lines in the record (= steps + 1: steps 0 through the last).
    pub lines: u64,
    /// Wall seconds from the first line to the last.
    pub seconds: f64,
    /// Steps per second over the first tenth of the run.
    pub rate_start: f64,
    /// Steps per second over the last tenth.
    pub rate_end: f64,
    /// Resident memory per process.
    pub rss: Vec<Rss>,
    /// What the storm sent, when there was one.
    pub storm: Option<StormCounts>,
    /// Refusals the Events reported during the run, folded counts included.
    pub refusals: std::collections::BTreeMap<String, u64>,
}

fn rss_kb(pid: u32) -> anyhow::Result<u64> {
    let path = format!("/proc/{pid}/status");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {path}"))?;
    text.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .with_context(|| format!("{path}: no VmRSS line"))
}

/// Counts the lines of a growing file from where it last stopped.
struct LineCounter {
    file: Option<std::fs::File>,
    path: PathBuf,
    offset: u64,
    lines: u64,
    buf: Vec<u8>,
}

impl LineCounter {
    fn new(path: &Path) -> Self {
        Self {
            file: None,
            path: path.to_path_buf(),
            offset: 0,
            lines: 0,
            buf: vec![0; 1 << 16],
        }
    }
    fn poll(&mut self) -> anyhow::Result<u64> {
        if self.file.is_none() {
            self.file = std::fs::File::open(&self.path).ok();
        }
        if let Some(f) = &mut self.file {
            f.seek(SeekFrom::Start(self.offset))?;
            loop {
                let n = f.read(&mut self.buf)?;
                if n == 0 {
                    break;
                }
                self.offset += n as u64;
                self.lines += self.buf[..n].iter().filter(|b| **b == b'\n').count() as u64;
            }
        }
        Ok(self.lines)
    }
}

/// Run the soak with `exe` (the wmra binary).
pub async fn run(exe: &Path, args: &SoakArgs) -> anyhow::Result<SoakReport> {
    if args.steps == 0 {
        bail!("--steps 0: must be >= 1");
    }
    if !(args.storm_rate.is_finite() && args.storm_rate > 0.0 && args.storm_rate <= 1e6) {
        bail!("--storm-rate {}: must be in (0, 1e6]", args.storm_rate);
    }
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout {}: must be > 0 s", args.timeout);
    }
    let (dir, temporary) = match &args.dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("wmra-soak-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let record = dir.join("soak.jsonl");
    let _ = std::fs::remove_file(&record);
    let params = dir.join("plant.toml");
    std::fs::write(&params, format!("max_steps = {}\n", args.steps))
        .with_context(|| format!("writing {}", params.display()))?;
    let mut mesh = Mesh::new(exe, "soak", 5)?;
    mesh.rust_log = "warn".into();
    let rec = record.display().to_string();
    let par = params.display().to_string();
    // This process's client first, so that it hears the plant's first statuses.
    let session = mesh.args(4).open().await?;
    let topics = mesh.args(4).topics()?;
    let mut client = crate::routed::Client::join(&session, &topics, "soak").await?;
    let mut procs: Vec<Proc> = vec![
        mesh.spawn(0, &["planner"], &[], Some(&dir))?,
        mesh.spawn(1, &["dynamics"], &[], Some(&dir))?,
        mesh.spawn(2, &["bridge"], &["--record", &rec], Some(&dir))?,
        mesh.spawn(
            3,
            &["plant"],
            &[
                "--start",
                "on-goal",
                "--wait-for",
                "bridge",
                "--params",
                &par,
            ],
            Some(&dir),
        )?,
    ];
    let result = async {
        client.wait_ready(Duration::from_secs(60)).await?;
        let stop = StormStop::default();
        let storm_task = args.storm.map(|kinds| {
            let (s, t, stop, rate) = (
                session.clone(),
                topics.clone(),
                stop.clone(),
                args.storm_rate,
            );
            let epoch = client.epoch();
            tokio::spawn(async move { storm::storm(&s, &t, epoch, kinds, rate, 6, stop).await })
        });
        let watched = watch(&client, &procs, &record, args).await;
        stop.stop();
        let counts = match storm_task {
            Some(t) => Some(
                tokio::time::timeout(Duration::from_secs(10), t)
                    .await
                    .context("the storm did not stop within 10 s")?
                    .context("the storm task")??,
            ),
            None => None,
        };
        let mut report = watched?;
        report.storm = counts;
        crate::routed::count_refusals(&client, Duration::from_secs(2), &mut report.refusals)
            .await?;
        anyhow::Ok(report)
    }
    .await;
    // The bridge exits by itself once its record is complete.
    let bridge_done = wait_exit(&mut procs[2], Duration::from_secs(60)).await;
    for p in procs.iter_mut() {
        let _ = p.stop(Duration::from_secs(10)).await;
    }
    let _ = session.close().await;
    let mut report = result?;
    bridge_done?;
    let lines = LineCounter::new(&record).poll()?;
    if lines != report.steps + 1 {
        bail!(
            "the record {} has {lines} lines for steps 0..={}: expected {}",
            record.display(),
            report.steps,
            report.steps + 1
        );
    }
    report.lines = lines;
    if temporary {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(report)
}

async fn wait_exit(p: &mut Proc, within: Duration) -> anyhow::Result<()> {
    let deadline = Instant::now() + within;
    loop {
        if let Some(s) = p.child.try_wait()? {
            if !s.success() {
                bail!("`wmra {}` exited with {s}", p.name);
            }
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("`wmra {}` had not exited {within:?} after the run", p.name);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Send the goal, then sample the record's growth and the processes' memory until the plant
/// says FINISHED.
async fn watch(
    client: &crate::routed::Client,
    procs: &[Proc],
    record: &Path,
    args: &SoakArgs,
) -> anyhow::Result<SoakReport> {
    client.send_goal([0.20, 0.30, 0.25], 2.0).await?;
    let mut counter = LineCounter::new(record);
    let mut samples: Vec<(Instant, u64)> = Vec::new();
    let mut rss_start: Option<Vec<u64>> = None;
    let mut refusals = std::collections::BTreeMap::new();
    let tenth = (args.steps / 10).max(1);
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(args.timeout);
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    let finished_step = loop {
        tokio::select! {
            biased;
            c = client.clock.recv_raw() => {
                if let Ok(c) = c? {
                    // The run's own plant: its epoch (a storm's statuses are of another).
                    let ours = client.epoch().is_some_and(|e| e == wmra_proto::epoch_of(&c));
                    if ours && c.phase == v1::ClockPhase::Finished as i32 {
                        break c.step;
                    }
                }
            }
            e = client.events.recv_raw() => {
                if let Ok(e) = e? {
                    if e.severity != v1::Severity::Info as i32 || e.code.ends_with("_ignored") {
                        *refusals.entry(e.code.clone()).or_insert(0) += 1 + wmra_bus::folded_count(&e.message);
                    }
                }
            }
            _ = tick.tick() => {
                let n = counter.poll()?;
                samples.push((Instant::now(), n));
                if rss_start.is_none() && n >= tenth {
                    rss_start = Some(procs.iter().map(|p| rss_kb(p.child.id())).collect::<anyhow::Result<_>>()?);
                }
            }
            () = tokio::time::sleep_until(deadline) => {
                bail!("the soak had not finished within {} s (--timeout)", args.timeout);
            }
        }
    };
    let rss_end: Vec<u64> = procs
        .iter()
        .map(|p| rss_kb(p.child.id()))
        .collect::<anyhow::Result<_>>()?;
    // The bridge's last lines are written as the plant finishes.
    let total = finished_step + 1;
    let flushed_by = Instant::now() + Duration::from_secs(10);
    while samples.last().is_none_or(|(_, n)| *n < total) && Instant::now() < flushed_by {
        tokio::time::sleep(Duration::from_millis(50)).await;
        let n = counter.poll()?;
        samples.push((Instant::now(), n));
    }
    let rss_start = rss_start.unwrap_or_else(|| rss_end.clone());
    // Rates from the samples: the first and the last tenth of the lines.
    let rate_between = |lo: u64, hi: u64| -> f64 {
        let a = samples.iter().find(|(_, n)| *n >= lo);
        let b = samples.iter().find(|(_, n)| *n >= hi);
        match (a, b) {
            (Some(a), Some(b)) if b.0 > a.0 => (b.1 - a.1) as f64 / (b.0 - a.0).as_secs_f64(),
            _ => f64::NAN,
        }
    };
    let rate_start = rate_between(1, tenth);
    let rate_end = rate_between(total.saturating_sub(tenth), total);
    let seconds = match (samples.iter().find(|(_, n)| *n >= 1), samples.last()) {
        (Some(a), Some(b)) => (b.0 - a.0).as_secs_f64(),
        _ => f64::NAN,
    };
    Ok(SoakReport {
        steps: finished_step,
        lines: 0,
        seconds,
        rate_start,
        rate_end,
        rss: procs
            .iter()
            .zip(rss_start.iter().zip(&rss_end))
            .map(|(p, (s, e))| Rss {
                process: p.name.clone(),
                start_kb: *s,
                end_kb: *e,
            })
            .collect(),
        storm: None,
        refusals,
    })
}
