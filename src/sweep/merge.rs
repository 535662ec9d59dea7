//! `wmra sweep merge DIR... --out DIR`: the shards of one sweep into the sweep's
//! `results.csv`, `summary.json` and `summary.png`.
//!
//! **Checks**, each refusal naming the folder, the field and the bound or the other value,
//! before anything is written:
//!
//! - every DIR holds a `shard.json` of format [`FORMAT`](super::shard::FORMAT) (a folder
//!   without one is not a finished shard) and a `rows.jsonl`;
//! - in each manifest, `shard < shards`, and `indices` is the rule's (`from = shard`,
//!   `step = shards`, `count` = the runs below `sweep.runs` with `index % shards == shard`);
//! - every manifest has the first DIR's `wmra` version, `shards` and `sweep` (`sha256` of
//!   the sweep file, `models`, `runs`, `header`, `dof`; `file` may differ);
//! - each line of `rows.jsonl` parses, and line j holds run `from + j × step`; there are
//!   `count` lines;
//! - every run index of the sweep is held exactly once and every shard 0..N-1 is given exactly
//!   once: missing and doubled runs are named (as ranges) with the shards they belong to and
//!   the folders that doubled them;
//! - `--out` is none of the shard folders.
//!
//! **Outputs.** `results.csv` and `summary.png` come from the same writers as the unsharded
//! sweep's, fed the stored rows in run order, so they are byte for byte the unsharded sweep's
//! except for the wall-clock cells (`wall_ms`, which are each shard's own measurements). The
//! figure's title names the sweep file as shard 0's command line gave it. `summary.json`
//! counts the runs, successes, failures and steps of all rows; `jobs` is the shards' threads
//! together, `seconds` the longest shard's parallel phase (the sweep's when the shards run at
//! once), and the rates are over that.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;

use super::exec::Row;
use super::shard::{Manifest, Shard, StoredRow, FORMAT, MANIFEST, ROWS, RULE};
use super::Summary;

/// `wmra sweep merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// The shard folders (the --out of each `wmra sweep FILE --shard K/N`), in any order.
    #[arg(value_name = "DIR", required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// Output folder (created if missing): results.csv, summary.png, summary.json.
    #[arg(long, value_name = "DIR", default_value = "sweep-out")]
    pub out: PathBuf,
}

/// Why shards are refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    /// A folder without a manifest.
    #[error("{dir}: no {MANIFEST}: not a finished shard (`wmra sweep FILE --shard K/N --out DIR` writes it last)")]
    NoManifest {
        /// The folder.
        dir: String,
    },
    /// A file that does not read or parse.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A field out of its bound.
    #[error("{path}: {field} = {value}: must be {bound}")]
    Bound {
        /// The file.
        path: String,
        /// The field.
        field: String,
        /// Its value.
        value: String,
        /// The bound.
        bound: String,
    },
    /// Two shards that are not of one sweep.
    #[error("{path}: {field} = {value}, but {other_path} has {other}: not shards of one sweep")]
    Mismatch {
        /// The later folder's manifest.
        path: String,
        /// The field.
        field: String,
        /// Its value there.
        value: String,
        /// The first folder's manifest.
        other_path: String,
        /// Its value there.
        other: String,
    },
    /// Runs missing or held twice, shards missing or given twice.
    #[error("{0}")]
    Coverage(String),
    /// `--out` is a shard folder.
    #[error("--out {out} is the shard folder {dir}: merge into another folder")]
    OutIsShard {
        /// `--out`.
        out: String,
        /// The shard folder.
        dir: String,
    },
}

/// The merged sweep: its rows in run order with their parameter cells, and what the outputs
/// need from the manifests.
#[derive(Debug)]
pub struct Merged {
    /// The first manifest (shard 0's when it is given).
    pub manifest: Manifest,
    /// Each row's raw parameter cells, in run order.
    pub params: Vec<Vec<String>>,
    /// The rows, in run order.
    pub rows: Vec<Row>,
    /// The shards' threads together.
    pub jobs: usize,
    /// The longest shard's parallel phase, s.
    pub seconds: f64,
}

fn read_manifest(dir: &Path) -> Result<Manifest, MergeError> {
    let path = dir.join(MANIFEST);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(MergeError::NoManifest {
                dir: dir.display().to_string(),
            })
        }
        Err(e) => {
            return Err(MergeError::File {
                path: path.display().to_string(),
                message: e.to_string(),
            })
        }
    };
    let file = |message: String| MergeError::File {
        path: path.display().to_string(),
        message,
    };
    // The format first, so that another version's manifest says so rather than failing on a
    // field.
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| file(e.to_string()))?;
    match v.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        other => {
            return Err(MergeError::Bound {
                path: path.display().to_string(),
                field: "format".into(),
                value: format!("{other:?}"),
                bound: format!("{FORMAT:?} (a shard of this version of wmra)"),
            })
        }
    }
    let m: Manifest = serde_json::from_value(v).map_err(|e| file(e.to_string()))?;
    let bound = |field: &str, value: String, bound: String| MergeError::Bound {
        path: path.display().to_string(),
        field: field.into(),
        value,
        bound,
    };
    if m.rule != RULE {
        return Err(bound("rule", format!("{:?}", m.rule), format!("{RULE:?}")));
    }
    if m.shards == 0 || m.shards > super::shard::MAX_SHARDS {
        return Err(bound(
            "shards",
            m.shards.to_string(),
            format!("in 1..={}", super::shard::MAX_SHARDS),
        ));
    }
    if m.shard >= m.shards {
        return Err(bound(
            "shard",
            m.shard.to_string(),
            format!("< shards = {}", m.shards),
        ));
    }
    let rule = Shard {
        index: m.shard,
        count: m.shards,
    };
    let want = rule.len_of(m.sweep.runs);
    for (field, value, expect) in [
        ("indices.from", m.indices.from, m.shard),
        ("indices.step", m.indices.step, m.shards),
        ("indices.count", m.indices.count, want),
    ] {
        if value != expect {
            return Err(bound(
                field,
                value.to_string(),
                format!(
                    "{expect} (shard {rule} of a sweep of {} runs, by the rule {RULE})",
                    m.sweep.runs
                ),
            ));
        }
    }
    Ok(m)
}

/// The fields two shards of one sweep share, as (name, value).
fn shared(m: &Manifest) -> Vec<(&'static str, String)> {
    vec![
        ("wmra", m.wmra.clone()),
        ("shards", m.shards.to_string()),
        ("sweep.sha256", m.sweep.sha256.clone()),
        (
            "sweep.models",
            serde_json::to_string(&m.sweep.models).unwrap_or_default(),
        ),
        ("sweep.runs", m.sweep.runs.to_string()),
        ("sweep.header", format!("{:?}", m.sweep.header)),
        ("sweep.dof", m.sweep.dof.to_string()),
    ]
}

/// Read one shard's `rows.jsonl`, checking each line's index against the manifest.
fn read_rows(dir: &Path, m: &Manifest) -> Result<Vec<(Vec<String>, Row)>, MergeError> {
    let path = dir.join(ROWS);
    let p = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|e| MergeError::File {
        path: p.clone(),
        message: e.to_string(),
    })?;
    let mut out = Vec::with_capacity(m.indices.count);
    for (j, line) in text.lines().enumerate() {
        let at = |message: String| MergeError::File {
            path: p.clone(),
            message: format!("line {}: {message}", j + 1),
        };
        let stored: StoredRow = serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
        let want = m.indices.from + j * m.indices.step;
        if j >= m.indices.count || stored.index != want {
            return Err(at(format!(
                "run index {}: line {} of shard {}/{} must hold run {want}{}",
                stored.index,
                j + 1,
                m.shard,
                m.shards,
                if j >= m.indices.count {
                    format!(", but the shard holds only {} runs", m.indices.count)
                } else {
                    String::new()
                }
            )));
        }
        if stored.params.len() != params_of(&m.sweep.header, m.sweep.dof) {
            return Err(at(format!(
                "run {}: {} parameter cells, the header has {}",
                stored.index,
                stored.params.len(),
                params_of(&m.sweep.header, m.sweep.dof)
            )));
        }
        out.push(stored.into_row().map_err(at)?);
    }
    if out.len() != m.indices.count {
        return Err(MergeError::File {
            path: p,
            message: format!(
                "{} rows, but {MANIFEST} says the shard holds {} (runs {}..{} step {})",
                out.len(),
                m.indices.count,
                m.indices.from,
                m.sweep.runs,
                m.indices.step
            ),
        });
    }
    Ok(out)
}

/// The parameter columns of a header: all but `index` and the measurements.
fn params_of(header: &str, dof: usize) -> usize {
    let measures = super::output::MEASURES.len() + usize::from(dof > 4);
    header.split(',').count().saturating_sub(1 + measures)
}

/// `idx` (sorted) as ranges `a-b`, at most `max` of them, then how many runs in all.
pub fn ranges(idx: &[usize], max: usize) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && idx[j + 1] == idx[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            idx[i].to_string()
        } else {
            format!("{}-{}", idx[i], idx[j])
        });
        i = j + 1;
    }
    let n = parts.len();
    if n > max {
        parts.truncate(max);
        parts.push(format!("... ({} runs in all)", idx.len()));
    }
    parts.join(", ")
}

/// Read and check the shard folders `dirs` and gather their rows in run order.
pub fn gather(dirs: &[PathBuf]) -> Result<Merged, MergeError> {
    let manifests = dirs
        .iter()
        .map(|d| read_manifest(d))
        .collect::<Result<Vec<_>, _>>()?;
    let Some(first) = manifests.first() else {
        return Err(MergeError::Coverage("no shard folder given".into()));
    };
    let first_path = dirs[0].join(MANIFEST).display().to_string();
    let base = shared(first);
    for (d, m) in dirs.iter().zip(&manifests).skip(1) {
        for ((field, value), (_, other)) in shared(m).into_iter().zip(&base) {
            if &value != other {
                return Err(MergeError::Mismatch {
                    path: d.join(MANIFEST).display().to_string(),
                    field: field.into(),
                    value,
                    other_path: first_path.clone(),
                    other: other.clone(),
                });
            }
        }
    }
    let (runs, n) = (first.sweep.runs, first.shards);

    // Which folders give each shard.
    let mut given: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, m) in manifests.iter().enumerate() {
        given[m.shard].push(i);
    }
    let missing_shards: Vec<usize> = (0..n).filter(|k| given[*k].is_empty()).collect();
    let doubled_shards: Vec<usize> = (0..n).filter(|k| given[*k].len() > 1).collect();
    if !missing_shards.is_empty() || !doubled_shards.is_empty() {
        let rule = |k: usize| Shard { index: k, count: n };
        let mut why = Vec::new();
        if !missing_shards.is_empty() {
            let idx: Vec<usize> = (0..runs).filter(|i| given[i % n].is_empty()).collect();
            let shards: Vec<String> = missing_shards
                .iter()
                .take(12)
                .map(|k| format!("{} ({} runs)", rule(*k), rule(*k).len_of(runs)))
                .collect();
            why.push(format!(
                "runs missing: {} ({} of {runs}): shard{} {}{} not given",
                if idx.is_empty() {
                    "none".to_string()
                } else {
                    ranges(&idx, 12)
                },
                idx.len(),
                if missing_shards.len() == 1 { "" } else { "s" },
                shards.join(", "),
                if missing_shards.len() > 12 {
                    format!(" ... ({} shards in all)", missing_shards.len())
                } else {
                    String::new()
                }
            ));
        }
        if !doubled_shards.is_empty() {
            let idx: Vec<usize> = (0..runs).filter(|i| given[i % n].len() > 1).collect();
            let shards: Vec<String> = doubled_shards
                .iter()
                .take(12)
                .map(|k| {
                    let folders: Vec<String> = given[*k]
                        .iter()
                        .map(|i| dirs[*i].display().to_string())
                        .collect();
                    format!(
                        "{} given {} times ({})",
                        rule(*k),
                        given[*k].len(),
                        folders.join(", ")
                    )
                })
                .collect();
            why.push(format!(
                "runs doubled: {} ({} of {runs}): shard {}",
                if idx.is_empty() {
                    "none".to_string()
                } else {
                    ranges(&idx, 12)
                },
                idx.len(),
                shards.join("; shard ")
            ));
        }
        return Err(MergeError::Coverage(format!(
            "{n} shards of {runs} runs: {}",
            why.join("; ")
        )));
    }

    // Every shard once: each run is in exactly one shard's rows; interleave them.
    let mut per_shard: Vec<std::vec::IntoIter<(Vec<String>, Row)>> = Vec::with_capacity(n);
    for folders in &given {
        let i = folders[0];
        per_shard.push(read_rows(&dirs[i], &manifests[i])?.into_iter());
    }
    let mut params = Vec::with_capacity(runs);
    let mut rows = Vec::with_capacity(runs);
    for i in 0..runs {
        let (p, r) = per_shard[i % n].next().ok_or_else(|| {
            MergeError::Coverage(format!("run {i}: not in shard {}/{n}'s rows", i % n))
        })?;
        params.push(p);
        rows.push(r);
    }
    let jobs = manifests.iter().map(|m| m.summary.jobs).sum();
    let seconds = manifests
        .iter()
        .map(|m| m.summary.seconds)
        .fold(0.0, f64::max);
    let lead = given[0][0];
    Ok(Merged {
        manifest: manifests[lead].clone(),
        params,
        rows,
        jobs,
        seconds,
    })
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// `wmra sweep merge`: check, gather, write the sweep's outputs, print the summary.
pub fn run(args: &MergeArgs) -> anyhow::Result<Summary> {
    let started = Instant::now();
    for d in &args.dirs {
        if same_dir(d, &args.out) {
            return Err(MergeError::OutIsShard {
                out: args.out.display().to_string(),
                dir: d.display().to_string(),
            }
            .into());
        }
    }
    let merged = gather(&args.dirs)?;
    let read = started.elapsed().as_secs_f64();
    let summary = super::summarize(&merged.rows, merged.jobs, merged.seconds);
    std::fs::create_dir_all(&args.out).with_context(|| format!("--out {}", args.out.display()))?;
    let id = &merged.manifest.sweep;
    let written = super::write_outputs(
        &args.out,
        &id.file,
        &summary,
        &id.header,
        id.dof,
        &merged.params,
        &merged.rows,
    )?;
    println!("{summary}");
    let all = started.elapsed().as_secs_f64();
    println!(
        "merged {} shards in {all:.3} s (reading and checking {read:.3} s, writing {:.3} s): {written}",
        merged.manifest.shards,
        all - read,
    );
    Ok(summary)
}
