//! `wmra fuzz`: a deterministic, seeded, structure-aware fuzz driver on stable Rust (no
//! libFuzzer). For every target ([`targets`]: each message decoder and validator, the
//! `wmra model` line parser, every TOML loader) it generates `execs` inputs from the seed —
//! random bytes, truncations and byte-level mutations of valid inputs, and valid inputs with
//! one to three fields broken ([`wire`] for protobuf, [`text`] for TOML and JSON) — and feeds
//! each to the target under `catch_unwind`. A panic is counted and its input saved; an input
//! that runs longer than `timeout` is a hang: the run stops and the input is saved. The same
//! seed gives the same inputs.

pub mod targets;
pub mod text;
pub mod wire;

use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use targets::{Kind, Target};

/// What to fuzz and how long.
#[derive(Debug, Clone, clap::Args)]
pub struct FuzzArgs {
    /// Targets to run (repeatable; default: all). `--list` prints them.
    #[arg(long = "target", value_name = "NAME")]
    pub targets: Vec<String>,
    /// Inputs per target.
    #[arg(long, default_value_t = 1_000_000)]
    pub execs: u64,
    /// Seed of the input generator (the same seed gives the same inputs).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Longest one input may take before it counts as a hang, ms.
    #[arg(long, default_value_t = 2000)]
    pub timeout_ms: u64,
    /// Where inputs that panicked or hung are saved.
    #[arg(long, default_value = "fuzz-failures", value_name = "DIR")]
    pub out: PathBuf,
    /// Print the target names and exit.
    #[arg(long)]
    pub list: bool,
    /// Feed one saved input (with --target) instead of generating: a panic shows in full.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
}

/// What one target did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TargetReport {
    /// Target name.
    pub target: String,
    /// Inputs fed.
    pub execs: u64,
    /// Inputs the target accepted (structure-aware inputs reach past the decoder).
    pub accepted: u64,
    /// Inputs that panicked.
    pub panics: u64,
    /// Wall seconds.
    pub seconds: f64,
    /// Inputs per second.
    pub execs_per_s: f64,
    /// The slowest input, ms.
    pub slowest_ms: f64,
    /// The first panic's message, when there was one.
    pub first_panic: Option<String>,
}

/// What a whole run did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Report {
    /// Seed.
    pub seed: u64,
    /// One entry per target, in order.
    pub targets: Vec<TargetReport>,
    /// Panics over all targets.
    pub panics: u64,
    /// Inputs saved (panics).
    pub saved: Vec<PathBuf>,
}

/// A run that could not finish.
#[derive(Debug, thiserror::Error)]
pub enum FuzzError {
    /// An input ran past the time bound.
    #[error("fuzz target {target}: input {index} ran longer than {timeout:?} (a hang); saved to {saved}")]
    Hang {
        /// Target.
        target: String,
        /// Input index.
        index: u64,
        /// The bound.
        timeout: Duration,
        /// Where the input is.
        saved: String,
    },
    /// Bad arguments or an I/O error.
    #[error(transparent)]
    Other(#[from] anyhow::Error),
}

/// Most inputs saved per target.
const MAX_SAVED: u64 = 20;

/// The input being run, watched by the caller's thread.
#[derive(Debug, Default)]
struct Watch {
    /// Nanoseconds since `base` when the current input started; 0 between inputs.
    started_ns: AtomicU64,
    index: AtomicU64,
    target: Mutex<String>,
    input: Mutex<Vec<u8>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// One generated input for `target`, from `rng`.
pub fn generate(rng: &mut StdRng, kind: Kind, seeds: &[Vec<u8>]) -> Vec<u8> {
    let seed = &seeds[rng.random_range(0..seeds.len())];
    match rng.random_range(0..100) {
        // Random bytes, now and then long.
        0..10 => {
            let n = if rng.random_bool(0.05) {
                rng.random_range(0..8192)
            } else {
                rng.random_range(0..128)
            };
            (0..n).map(|_| rng.random()).collect()
        }
        // Truncations.
        10..25 => seed[..rng.random_range(0..=seed.len())].to_vec(),
        // Byte-level mutations.
        25..40 => {
            let mut v = seed.clone();
            for _ in 0..rng.random_range(1..8) {
                let i = rng.random_range(0..=v.len());
                match rng.random_range(0..4) {
                    0 if i < v.len() => v[i] ^= 1 << rng.random_range(0..8),
                    1 => v.insert(i, rng.random()),
                    2 if i < v.len() => {
                        v.remove(i);
                    }
                    _ if i < v.len() => v[i] = rng.random(),
                    _ => v.push(rng.random()),
                }
            }
            v
        }
        // Structure-aware: a valid input with fields broken.
        _ => match kind {
            Kind::Proto => wire::mutate(rng, seed),
            Kind::Toml => text::mutate_toml(rng, &String::from_utf8_lossy(seed))
                .map(String::into_bytes)
                .unwrap_or_else(|| seed.clone()),
            Kind::Json => text::mutate_json(rng, &String::from_utf8_lossy(seed))
                .map(String::into_bytes)
                .unwrap_or_else(|| seed.clone()),
        },
    }
}

fn save(out: &Path, target: &str, seed: u64, index: u64, input: &[u8]) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join(format!("{target}-seed{seed}-{index}.bin"));
    std::fs::write(&path, input).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// The name of the thread that runs the inputs: its panics are caught and counted, not printed.
const FUZZ_THREAD: &str = "wmra-fuzz";

/// Once per process: panics on the fuzz thread are kept for the report; every other thread's
/// go to the hook that was there before.
fn install_panic_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let prev = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            if std::thread::current().name() == Some(FUZZ_THREAD) {
                LAST_PANIC.with(|c| *c.borrow_mut() = Some(info.to_string()));
            } else {
                prev(info);
            }
        }));
    });
}

thread_local! {
    static LAST_PANIC: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

fn fuzz_target(
    t: &mut Target,
    args: &FuzzArgs,
    watch: &Watch,
    base: Instant,
    saved: &mut Vec<PathBuf>,
) -> anyhow::Result<TargetReport> {
    *lock(&watch.target) = t.name.to_string();
    // Each target's stream depends on the seed and its name only (not on which run with it).
    let name_hash = t.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    let mut rng = StdRng::seed_from_u64(args.seed ^ name_hash);
    let mut r = TargetReport {
        target: t.name.to_string(),
        execs: 0,
        accepted: 0,
        panics: 0,
        seconds: 0.0,
        execs_per_s: 0.0,
        slowest_ms: 0.0,
        first_panic: None,
    };
    let started = Instant::now();
    for i in 0..args.execs {
        let input = generate(&mut rng, t.kind, &t.seeds);
        {
            let mut slot = lock(&watch.input);
            slot.clear();
            slot.extend_from_slice(&input);
        }
        watch.index.store(i, Ordering::Relaxed);
        let t0 = Instant::now();
        watch
            .started_ns
            .store((t0 - base).as_nanos() as u64 + 1, Ordering::Release);
        let result = panic::catch_unwind(AssertUnwindSafe(|| (t.check)(&input)));
        watch.started_ns.store(0, Ordering::Release);
        r.slowest_ms = r.slowest_ms.max(t0.elapsed().as_secs_f64() * 1e3);
        r.execs += 1;
        match result {
            Ok(true) => r.accepted += 1,
            Ok(false) => {}
            Err(_) => {
                r.panics += 1;
                let msg = LAST_PANIC.with(|c| c.borrow_mut().take());
                if r.first_panic.is_none() {
                    r.first_panic = msg.or(Some("(no message)".into()));
                }
                if r.panics <= MAX_SAVED {
                    saved.push(save(&args.out, t.name, args.seed, i, &input)?);
                }
            }
        }
    }
    r.seconds = started.elapsed().as_secs_f64();
    r.execs_per_s = r.execs as f64 / r.seconds.max(1e-9);
    Ok(r)
}

fn selected(args: &FuzzArgs) -> anyhow::Result<Vec<Target>> {
    let all = targets::all(&wmra_model::Model::default())?;
    if args.targets.is_empty() {
        return Ok(all);
    }
    let names: Vec<&str> = all.iter().map(|t| t.name).collect();
    for n in &args.targets {
        if !names.contains(&n.as_str()) {
            anyhow::bail!("--target {n}: no such target (one of {})", names.join(", "));
        }
    }
    Ok(all
        .into_iter()
        .filter(|t| args.targets.iter().any(|n| n == t.name))
        .collect())
}

/// Run the targets `args` selects. Panics are counted in the report (and their inputs saved); a
/// hang is an error naming the target and where its input was saved.
pub fn run(args: &FuzzArgs) -> Result<Report, FuzzError> {
    let chosen = selected(args)?;
    run_targets(chosen, args)
}

/// Run `chosen` with the budget and seed of `args` (its target names are not used).
pub fn run_targets(mut chosen: Vec<Target>, args: &FuzzArgs) -> Result<Report, FuzzError> {
    if args.execs == 0 {
        return Err(anyhow::anyhow!("--execs 0: must be >= 1").into());
    }
    if !(1..=600_000).contains(&args.timeout_ms) {
        return Err(
            anyhow::anyhow!("--timeout-ms {}: must be in 1..=600000", args.timeout_ms).into(),
        );
    }
    let timeout = Duration::from_millis(args.timeout_ms);
    let watch = Arc::new(Watch::default());
    let base = Instant::now();
    let (tx, rx) = mpsc::channel();
    let worker_args = args.clone();
    let w = watch.clone();
    install_panic_hook();
    std::thread::Builder::new()
        .name(FUZZ_THREAD.into())
        .spawn(move || {
            let mut saved = Vec::new();
            let mut reports = Vec::new();
            for t in chosen.iter_mut() {
                match fuzz_target(t, &worker_args, &w, base, &mut saved) {
                    Ok(r) => reports.push(r),
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                }
            }
            let _ = tx.send(Ok((reports, saved)));
        })
        .context("starting the fuzz thread")?;
    let result = loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(r) => break r.map_err(FuzzError::from),
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                break Err(anyhow::anyhow!("the fuzz thread ended without a report").into())
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let s = watch.started_ns.load(Ordering::Acquire);
                if s == 0 {
                    continue;
                }
                let running = (base.elapsed().as_nanos() as u64).saturating_sub(s - 1);
                if running > timeout.as_nanos() as u64 {
                    let target = lock(&watch.target).clone();
                    let index = watch.index.load(Ordering::Relaxed);
                    let input = lock(&watch.input).clone();
                    let saved = save(&args.out, &target, args.seed, index, &input)?;
                    // The worker thread is left running the hung input; the caller exits.
                    break Err(FuzzError::Hang {
                        target,
                        index,
                        timeout,
                        saved: saved.display().to_string(),
                    });
                }
            }
        }
    };
    let (reports, saved) = result?;
    Ok(Report {
        seed: args.seed,
        panics: reports.iter().map(|r| r.panics).sum(),
        targets: reports,
        saved,
    })
}

/// Feed one saved input to `target` (the panic, if any, propagates with its message).
pub fn replay(target: &str, file: &Path) -> anyhow::Result<bool> {
    let input = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
    let mut all = targets::all(&wmra_model::Model::default())?;
    let t = all
        .iter_mut()
        .find(|t| t.name == target)
        .with_context(|| format!("--target {target}: no such target"))?;
    Ok((t.check)(&input))
}

/// `wmra fuzz`: run, print one JSON line per target and a summary; exit 1 on any panic or hang.
pub fn main(args: &FuzzArgs) -> anyhow::Result<i32> {
    if args.list {
        for t in targets::all(&wmra_model::Model::default())? {
            println!("{}", t.name);
        }
        return Ok(0);
    }
    if let Some(file) = &args.replay {
        let [target] = args.targets.as_slice() else {
            anyhow::bail!("--replay needs exactly one --target");
        };
        let accepted = replay(target, file)?;
        println!(
            "{target}: no panic ({})",
            if accepted { "accepted" } else { "refused" }
        );
        return Ok(0);
    }
    let report = match run(args) {
        Ok(r) => r,
        Err(e @ FuzzError::Hang { .. }) => {
            eprintln!("{e}");
            return Ok(1);
        }
        Err(FuzzError::Other(e)) => return Err(e),
    };
    for t in &report.targets {
        println!("{}", serde_json::to_string(t)?);
    }
    eprintln!(
        "{} targets x {} inputs (seed {}): {} panics{}",
        report.targets.len(),
        args.execs,
        report.seed,
        report.panics,
        if report.saved.is_empty() {
            String::new()
        } else {
            format!(", inputs saved in {}", args.out.display())
        }
    );
    Ok(if report.panics == 0 { 0 } else { 1 })
}
