//! One shard of a sweep: which runs `--shard K/N` holds, and what its folder holds for
//! `wmra sweep merge`.
//!
//! **The rule.** Shard K of N holds the runs whose index i (0-based, in run order) has
//! `i % N == K`: shard K's runs are K, K + N, K + 2N, ... below the sweep's run count. The
//! runs interleave, so neighbouring grid points (often of similar cost) spread over the
//! shards. N may exceed the run count: shards K ≥ runs hold no run and are still valid.
//!
//! **The folder** (`--out DIR` of the shard):
//!
//! - `rows.jsonl`: one JSON object per run held, in run order, each with its global `index`,
//!   the raw `params` cells of the swept keys, and every measurement of the row; numbers as
//!   strings in Rust's shortest round-trip form (`"0.1"`, `"NaN"`, `"inf"`), so that a merge
//!   reads back each value bit for bit.
//! - `results.csv`: the shard's rows as they appear in the sweep's `results.csv` (its
//!   header, global indices).
//! - `summary.json`: the shard's summary (its runs, its parallel phase).
//! - `runs/<index>.jsonl` with `--records`: each started run's record, named by its global
//!   index (the shards' `runs/` folders never share a name).
//! - `shard.json`, written last (a shard without it did not finish): the [`Manifest`].
//!
//! A shard draws no `summary.png`: the merge draws the sweep's.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};

use super::digest::sha256_hex;
use super::exec::Row;
use super::spec::Sweep;
use super::Summary;

/// The `format` of every manifest this version writes and reads.
pub const FORMAT: &str = "wmra-sweep-shard/1";

/// The rule, as the manifest states it.
pub const RULE: &str = "index % shards == shard";

/// The manifest's file name.
pub const MANIFEST: &str = "shard.json";

/// The stored rows' file name.
pub const ROWS: &str = "rows.jsonl";

/// Most shards of one sweep (the most runs a sweep may have).
pub const MAX_SHARDS: usize = super::spec::MAX_RUNS;

/// `--shard K/N`: shard K (0-based) of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K, in `0..count`.
    pub index: usize,
    /// N, in `1..=MAX_SHARDS`.
    pub count: usize,
}

impl Shard {
    /// Parse `K/N`: two whole numbers, N in 1..=10⁶, K < N.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected K/N, two whole numbers (e.g. 0/4)"))?;
        let num = |v: &str, what: &str| {
            v.trim().parse::<usize>().map_err(|_| {
                format!("{s:?}: {what} = {v:?} is not a whole number >= 0 (expected K/N, e.g. 0/4)")
            })
        };
        let (index, count) = (num(k, "K")?, num(n, "N")?);
        if count == 0 || count > MAX_SHARDS {
            return Err(format!("{s:?}: N = {count} must be in 1..={MAX_SHARDS}"));
        }
        if index >= count {
            return Err(format!(
                "{s:?}: K = {index} must be < N = {count} (shards are numbered 0 to N-1)"
            ));
        }
        Ok(Self { index, count })
    }

    /// Whether run `i` is this shard's.
    pub fn holds(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// How many of `runs` runs this shard holds.
    pub fn len_of(&self, runs: usize) -> usize {
        runs.saturating_sub(self.index).div_ceil(self.count)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What identifies a sweep: equal in every shard of one sweep (except `file`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepId {
    /// The sweep file as given on the shard's command line: the figure's title names it.
    pub file: String,
    /// SHA-256 of the sweep file's bytes (what `sha256sum FILE` prints).
    pub sha256: String,
    /// SHA-256 of each model file the runs use, by its path as written in the sweep file.
    pub models: BTreeMap<String, String>,
    /// The sweep's run count.
    pub runs: usize,
    /// The header line of the sweep's `results.csv`.
    pub header: String,
    /// The largest DOF count of the sweep's models (the peak-force cells of each row).
    pub dof: usize,
}

/// The run indices a shard holds: `from`, `from + step`, ... (`count` of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Indices {
    /// The first (K).
    pub from: usize,
    /// The step (N).
    pub step: usize,
    /// How many.
    pub count: usize,
}

/// `shard.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// The version of the `wmra` that ran the shard.
    pub wmra: String,
    /// The sweep.
    pub sweep: SweepId,
    /// K.
    pub shard: usize,
    /// N.
    pub shards: usize,
    /// [`RULE`].
    pub rule: String,
    /// The run indices in `rows.jsonl`.
    pub indices: Indices,
    /// Whether `runs/` holds the records of the shard's started runs.
    pub records: bool,
    /// The shard's own summary.
    pub summary: Summary,
}

/// The identity of the sweep loaded from `file`: the file's digest and its models'.
pub fn identity(file: &Path, sweep: &Sweep, header: String, dof: usize) -> anyhow::Result<SweepId> {
    let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
    let dir = file.parent().unwrap_or(Path::new("."));
    let mut models = BTreeMap::new();
    for p in sweep.runs.iter().filter_map(|r| r.layer.model.as_ref()) {
        let key = p.display().to_string();
        if models.contains_key(&key) {
            continue;
        }
        let path = dir.join(p);
        let m = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        models.insert(key, sha256_hex(&m));
    }
    Ok(SweepId {
        file: file.display().to_string(),
        sha256: sha256_hex(&bytes),
        models,
        runs: sweep.runs.len(),
        header,
        dof,
    })
}

/// One line of `rows.jsonl`: a row with its parameter cells, numbers as round-trip strings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredRow {
    /// Global run index.
    pub index: usize,
    /// The raw cells of the swept keys.
    pub params: Vec<String>,
    /// [`Row::success`].
    pub success: bool,
    /// [`Row::reason`].
    pub reason: String,
    /// [`Row::steps`].
    pub steps: Option<u64>,
    /// [`Row::final_error`].
    pub final_error: Option<String>,
    /// [`Row::settle`].
    pub settle: Option<String>,
    /// [`Row::peak_tau`].
    pub peak_tau: Option<Vec<String>>,
    /// [`Row::peak_fraction`].
    pub peak_fraction: Option<Vec<String>>,
    /// [`Row::energy`].
    pub energy: Option<String>,
    /// [`Row::motion`].
    pub motion: Option<String>,
    /// [`Row::wall_ms`].
    pub wall_ms: String,
}

fn num(v: f64) -> String {
    v.to_string()
}

fn nums(v: &[f64]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn back(field: &str, s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .map_err(|_| format!("{field} = {s:?} is not a number"))
}

fn back_opt(field: &str, s: Option<&String>) -> Result<Option<f64>, String> {
    s.map(|s| back(field, s)).transpose()
}

fn back_vec(field: &str, s: Option<&Vec<String>>) -> Result<Option<Vec<f64>>, String> {
    s.map(|v| v.iter().map(|x| back(field, x)).collect())
        .transpose()
}

impl StoredRow {
    /// The stored form of `row` with its parameter cells.
    pub fn new(params: Vec<String>, row: &Row) -> Self {
        Self {
            index: row.index,
            params,
            success: row.success,
            reason: row.reason.clone(),
            steps: row.steps,
            final_error: row.final_error.map(num),
            settle: row.settle.map(num),
            peak_tau: row.peak_tau.as_deref().map(nums),
            peak_fraction: row.peak_fraction.as_deref().map(nums),
            energy: row.energy.map(num),
            motion: row.motion.map(num),
            wall_ms: num(row.wall_ms),
        }
    }

    /// The parameter cells and the row, every number bit for bit as stored.
    pub fn into_row(self) -> Result<(Vec<String>, Row), String> {
        let row = Row {
            index: self.index,
            success: self.success,
            final_error: back_opt("final_error", self.final_error.as_ref())?,
            settle: back_opt("settle", self.settle.as_ref())?,
            peak_tau: back_vec("peak_tau", self.peak_tau.as_ref())?,
            peak_fraction: back_vec("peak_fraction", self.peak_fraction.as_ref())?,
            energy: back_opt("energy", self.energy.as_ref())?,
            motion: back_opt("motion", self.motion.as_ref())?,
            wall_ms: back("wall_ms", &self.wall_ms)?,
            steps: self.steps,
            reason: self.reason,
        };
        Ok((self.params, row))
    }
}

/// Write `rows.jsonl` into `dir`.
pub fn write_rows(dir: &Path, params: &[Vec<String>], rows: &[Row]) -> anyhow::Result<PathBuf> {
    let path = dir.join(ROWS);
    let f = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
    for (p, r) in params.iter().zip(rows) {
        serde_json::to_writer(&mut w, &StoredRow::new(p.clone(), r))
            .with_context(|| format!("writing {}", path.display()))?;
        w.write_all(b"\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Write `shard.json` into `dir`: to a temporary name first, then renamed, so that a
/// `shard.json` is always whole.
pub fn write_manifest(dir: &Path, m: &Manifest) -> anyhow::Result<PathBuf> {
    let path = dir.join(MANIFEST);
    let tmp = dir.join(format!(".{MANIFEST}.tmp"));
    std::fs::write(&tmp, serde_json::to_string_pretty(m)? + "\n")
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(path)
}

/// Remove a `shard.json` left in `dir` by an earlier run: the folder is a finished shard only
/// once this run writes its own.
pub fn clear_manifest(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join(MANIFEST);
    match std::fs::remove_file(&path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("removing the old {}", path.display())),
    }
}
