//! The sweep file: `[base]`, `[grid]`, `[[run]]`, their validation and their expansion into
//! one [`RunSpec`] per run, in the documented order (see the `sweep` module docs).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use super::cells::Cells;
use wmra_model::chain::Chain;
use wmra_planner::Timing;

/// Most runs one file may expand to (a guard against a typo multiplying a grid).
pub const MAX_RUNS: usize = 1_000_000;

/// Why a sweep file is refused. Every variant names the key and where it came from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// The file could not be read.
    #[error("sweep file {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        message: String,
    },
    /// The TOML does not parse into a sweep (unknown key, wrong type...).
    #[error("sweep file: {0}")]
    Parse(String),
    /// A value is out of its bound.
    #[error("run {run} ({source_}): {key} = {value} is out of bounds: must be {bound}")]
    Bound {
        /// The first run the value is used by.
        run: usize,
        /// Where the value is written: `[base]`, `[grid] dt, value 2 of 3`, `[[run]] 4`.
        source_: String,
        /// The key.
        key: &'static str,
        /// The value as written.
        value: String,
        /// The bound, in words.
        bound: String,
    },
    /// A `[grid]` key has no value.
    #[error("[grid] {key}: empty list (a grid key needs at least one value)")]
    EmptyGrid {
        /// The key.
        key: &'static str,
    },
    /// Keys that cannot be combined the way they are written.
    #[error("{source_}: {message}")]
    Conflict {
        /// Where.
        source_: String,
        /// What.
        message: String,
    },
    /// Nothing to sweep, or too much.
    #[error("{0}")]
    Shape(String),
    /// A `model` file did not load.
    #[error("run {run} ({source_}): model = {path:?}: {message}")]
    Model {
        /// The first run that uses it.
        run: usize,
        /// Where the key is written.
        source_: String,
        /// The path as written.
        path: String,
        /// The model's error.
        message: String,
    },
}

/// `path` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PathName {
    /// The paper's cubic.
    Cubic,
    /// Quintic.
    Quintic,
}

/// `track_policy` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyName {
    /// Nearest reachable y_b.
    Nearest,
    /// Hold y_b at `track_position`.
    Fixed,
    /// Largest manipulability.
    Manipulability,
}

/// Declares the keys once: [`Layer`] (each key optional), [`Grid`] (each key a list), and
/// the per-key plumbing, all in the documented key order.
macro_rules! keys {
    ($($(#[$doc:meta])* $key:ident: $ty:ty),* $(,)?) => {
        /// The settings of one layer: `[base]`, one `[[run]]`, one grid point, or their merge.
        #[derive(Debug, Clone, Default, PartialEq, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct Layer {
            $($(#[$doc])* pub $key: Option<$ty>,)*
        }

        /// `[grid]`: each key a list of values.
        #[derive(Debug, Clone, Default, PartialEq, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct Grid {
            $($(#[$doc])* pub $key: Option<Vec<$ty>>,)*
        }

        /// Every key, in the documented order (the grid's nesting order, the CSV's columns).
        pub const KEYS: &[&str] = &[$(stringify!($key)),*];

        impl Layer {
            /// The keys this layer sets.
            pub fn set_keys(&self) -> Vec<&'static str> {
                let mut v = Vec::new();
                $(if self.$key.is_some() { v.push(stringify!($key)); })*
                v
            }
            /// Overwrite with every key `o` sets.
            fn overwrite(&mut self, o: &Layer) {
                $(if o.$key.is_some() { self.$key.clone_from(&o.$key); })*
            }
            /// The CSV column names of `key`.
            pub fn column_names(key: &str) -> Vec<String> {
                match key {
                    $(stringify!($key) => <$ty as Cells>::names(key),)*
                    _ => Vec::new(),
                }
            }
            /// The CSV cells of `key` in this layer.
            pub fn cells(&self, key: &str) -> Vec<String> {
                match key {
                    $(stringify!($key) => <$ty as Cells>::cells(self.$key.as_ref()),)*
                    _ => Vec::new(),
                }
            }
        }

        impl Grid {
            /// `(key, number of values)` of every key the grid sweeps, in key order.
            pub fn axes(&self) -> Vec<(&'static str, usize)> {
                let mut v = Vec::new();
                $(if let Some(vals) = &self.$key { v.push((stringify!($key), vals.len())); })*
                v
            }
            /// The layer setting only `key` to its value `i`.
            pub fn point(&self, key: &str, i: usize) -> Layer {
                let mut l = Layer::default();
                match key {
                    $(stringify!($key) => {
                        l.$key = self.$key.as_ref().and_then(|v| v.get(i)).cloned();
                    })*
                    _ => {}
                }
                l
            }
        }
    };
}

keys! {
    /// Tool goal [x, y, z], m (frame 0).
    goal: [f64; 3],
    /// Motion duration, s (omitted: the planner's shortest within the limits).
    duration: f64,
    /// Tool via points before the goal, m.
    via: Vec<[f64; 3]>,
    /// Joint path kind.
    path: PathName,
    /// How y_b is chosen (omitted: `fixed` when `track_position` is set, else `nearest`).
    track_policy: PolicyName,
    /// y_b (or s round the chair) for the `fixed` policy, m.
    track_position: f64,
    /// z_b of a model with a `[rail]`, m (omitted: the planner's choice).
    rail_position: f64,
    /// Solve and simulate without joint and track limits.
    ignore_limits: bool,
    /// Timing of a goal without a duration.
    timing: Timing,
    /// Critically damped gains on every coordinate: kp = w², kd = 2w (rad/s).
    natural_frequency: f64,
    /// Position gains, s⁻².
    kp: [f64; 4],
    /// Velocity gains, s⁻¹.
    kd: [f64; 4],
    /// Control period, s.
    dt: f64,
    /// RK4 sub-steps per control period.
    substeps: u32,
    /// Safety bound on the steps of a run.
    max_steps: u64,
    /// Point mass at the tool, kg.
    payload: f64,
    /// Model file (TOML), relative to the sweep file's folder.
    model: PathBuf,
}

/// The file as written.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Defaults of every run.
    #[serde(default)]
    pub base: Layer,
    /// The cartesian product.
    #[serde(default)]
    pub grid: Option<Grid>,
    /// Explicit overrides.
    #[serde(default)]
    pub run: Vec<Layer>,
}

/// One expanded run: its merged settings and the models it needs.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Index in run order (0-based).
    pub index: usize,
    /// `[base]`, then the grid point, then the `[[run]]` entry.
    pub layer: Layer,
    /// The model file's model (`None`: the default model).
    pub model: Option<Chain>,
}

/// A loaded, validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The runs, in order.
    pub runs: Vec<RunSpec>,
    /// The swept keys (set by `[grid]` or any `[[run]]`), in key order: the CSV's parameter
    /// columns.
    pub swept: Vec<&'static str>,
    /// The grid's axes `(key, values)` in nesting order (first slowest).
    pub axes: Vec<(&'static str, usize)>,
    /// `[[run]]` entries per grid point (1 when there are none).
    pub per_point: usize,
}

impl Sweep {
    /// Read and validate a sweep file; `model` paths are relative to its folder.
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|e| SpecError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, dir)
    }

    /// Parse and validate a sweep file's text; `model` paths are relative to `dir`.
    pub fn from_toml_str(text: &str, dir: &Path) -> Result<Self, SpecError> {
        let file: SweepFile = toml::from_str(text).map_err(|e| SpecError::Parse(e.to_string()))?;
        Self::new(file, dir)
    }

    /// Validate `file` and expand it.
    pub fn new(file: SweepFile, dir: &Path) -> Result<Self, SpecError> {
        let grid = file.grid.unwrap_or_default();
        let axes = grid.axes();
        if let Some((key, _)) = axes.iter().find(|(_, n)| *n == 0) {
            return Err(SpecError::EmptyGrid { key });
        }
        if axes.is_empty() && file.run.is_empty() {
            return Err(SpecError::Shape(
                "nothing to sweep: give a [grid] table with at least one key, or [[run]] tables"
                    .into(),
            ));
        }
        let per_point = file.run.len().max(1);
        let points: usize = axes.iter().fold(1usize, |a, (_, n)| a.saturating_mul(*n));
        let total = points.saturating_mul(per_point);
        if total > MAX_RUNS {
            return Err(SpecError::Shape(format!(
                "the sweep expands to {total} runs: at most {MAX_RUNS}"
            )));
        }
        // Strides of the row-major product: the last axis varies fastest.
        let mut strides = vec![per_point; axes.len()];
        for a in (0..axes.len().saturating_sub(1)).rev() {
            strides[a] = strides[a + 1] * axes[a + 1].1;
        }

        // Each value is checked where it is written.
        check_layer(&file.base, 0, "[base]")?;
        for (a, (key, n)) in axes.iter().enumerate() {
            for i in 0..*n {
                let src = format!("[grid] {key}, value {} of {n}", i + 1);
                check_layer(&grid.point(key, i), i * strides[a], &src)?;
            }
        }
        let grid_keys: Vec<&str> = axes.iter().map(|(k, _)| *k).collect();
        if gains_both(&grid_keys) {
            return Err(SpecError::Conflict {
                source_: "[grid]".into(),
                message: "natural_frequency and kp/kd are both swept: sweep one or the other"
                    .into(),
            });
        }
        for (j, entry) in file.run.iter().enumerate() {
            let src = format!("[[run]] {j}");
            check_layer(entry, j, &src)?;
            for key in entry.set_keys() {
                if grid_keys
                    .iter()
                    .any(|g| *g == key || (gain_key(g) && gain_key(key)))
                {
                    return Err(SpecError::Conflict {
                        source_: src,
                        message: format!(
                            "{key} is also swept by [grid]: a key (the gains natural_frequency / kp / kd count as one) is either in the grid or in the [[run]] list"
                        ),
                    });
                }
            }
        }

        // Models: each distinct file loaded once.
        let mut models: BTreeMap<PathBuf, Chain> = BTreeMap::new();
        let mut model_of = |p: &PathBuf, run: usize, src: &str| -> Result<(), SpecError> {
            if models.contains_key(p) {
                return Ok(());
            }
            let m = Chain::from_file(&dir.join(p)).map_err(|e| SpecError::Model {
                run,
                source_: src.to_string(),
                path: p.display().to_string(),
                message: e.to_string(),
            })?;
            models.insert(p.clone(), m);
            Ok(())
        };
        if let Some(p) = &file.base.model {
            model_of(p, 0, "[base]")?;
        }
        if let Some(list) = &grid.model {
            for (i, p) in list.iter().enumerate() {
                let a = grid_keys.iter().position(|k| *k == "model").unwrap_or(0);
                let src = format!("[grid] model, value {} of {}", i + 1, list.len());
                model_of(p, i * strides.get(a).copied().unwrap_or(1), &src)?;
            }
        }
        for (j, entry) in file.run.iter().enumerate() {
            if let Some(p) = &entry.model {
                model_of(p, j, &format!("[[run]] {j}"))?;
            }
        }

        let mut swept: Vec<&'static str> = grid_keys.clone();
        for entry in &file.run {
            swept.extend(entry.set_keys());
        }
        let swept: Vec<&'static str> = KEYS.iter().copied().filter(|k| swept.contains(k)).collect();

        let mut runs = Vec::with_capacity(total);
        let empty = [Layer::default()];
        let entries: &[Layer] = if file.run.is_empty() {
            &empty
        } else {
            &file.run
        };
        for p in 0..points {
            let mut point = file.base.clone();
            let mut rem = p;
            for (a, (key, _)) in axes.iter().enumerate() {
                let stride = strides[a] / per_point;
                merge(&mut point, &grid.point(key, rem / stride));
                rem %= stride;
            }
            for entry in entries {
                let mut layer = point.clone();
                merge(&mut layer, entry);
                let index = runs.len();
                if layer.goal.is_none() {
                    return Err(SpecError::Conflict {
                        source_: format!("run {index}"),
                        message: "goal is set by none of [base], [grid], [[run]]".into(),
                    });
                }
                let model = layer.model.as_ref().and_then(|p| models.get(p)).cloned();
                runs.push(RunSpec {
                    index,
                    layer,
                    model,
                });
            }
        }
        Ok(Self {
            runs,
            swept,
            axes,
            per_point,
        })
    }
}

fn gain_key(k: &str) -> bool {
    matches!(k, "natural_frequency" | "kp" | "kd")
}

fn gains_both(keys: &[&str]) -> bool {
    keys.contains(&"natural_frequency") && (keys.contains(&"kp") || keys.contains(&"kd"))
}

/// Apply `o` over `acc`: `natural_frequency` replaces kp and kd set earlier; kp or kd replace
/// an earlier `natural_frequency`, whose gains the other one keeps.
pub fn merge(acc: &mut Layer, o: &Layer) {
    if o.natural_frequency.is_some() {
        acc.kp = None;
        acc.kd = None;
    }
    if o.kp.is_some() || o.kd.is_some() {
        if let Some(w) = acc.natural_frequency.take() {
            let g = wmra_dynamics::Gains::critically_damped(w);
            acc.kp = Some(std::array::from_fn(|i| g.kp[i]));
            acc.kd = Some(std::array::from_fn(|i| g.kd[i]));
        }
    }
    acc.overwrite(o);
}

struct Bad {
    key: &'static str,
    value: String,
    bound: String,
}

fn bad(key: &'static str, value: impl std::fmt::Display, bound: &str) -> Bad {
    Bad {
        key,
        value: value.to_string(),
        bound: bound.to_string(),
    }
}

fn point_ok(p: &[f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite() && v.abs() <= 100.0)
}

fn fmt3(p: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", p[0], p[1], p[2])
}

/// Each value of `l` against its own bound (the bounds of `wmra run`'s flags and the
/// services' parameters); combinations are judged per run.
fn check_layer(l: &Layer, run: usize, source: &str) -> Result<(), SpecError> {
    check_values(l).map_err(|b| SpecError::Bound {
        run,
        source_: source.to_string(),
        key: b.key,
        value: b.value,
        bound: b.bound,
    })?;
    if l.natural_frequency.is_some() && (l.kp.is_some() || l.kd.is_some()) {
        return Err(SpecError::Conflict {
            source_: source.to_string(),
            message: "natural_frequency and kp/kd are both set: give one or the other".into(),
        });
    }
    Ok(())
}

fn check_values(l: &Layer) -> Result<(), Bad> {
    if let Some(g) = &l.goal {
        if !point_ok(g) {
            return Err(bad("goal", fmt3(g), "finite and within ±100 m"));
        }
    }
    if let Some(d) = l.duration {
        if !wmra_proto::check::goal_duration_ok(d) {
            return Err(bad("duration", d, "in (0, 3600] s"));
        }
    }
    if let Some(v) = &l.via {
        if let Some(p) = v.iter().find(|p| !point_ok(p)) {
            return Err(bad("via", fmt3(p), "finite and within ±100 m"));
        }
        if v.len() > 64 {
            return Err(bad(
                "via",
                format!("{} points", v.len()),
                "at most 64 points",
            ));
        }
    }
    if let Some(y) = l.track_position {
        if !(y.is_finite() && y.abs() <= 100.0) {
            return Err(bad("track_position", y, "finite and within ±100 m"));
        }
    }
    if let Some(z) = l.rail_position {
        if !(z.is_finite() && z.abs() <= 100.0) {
            return Err(bad("rail_position", z, "finite and within ±100 m"));
        }
    }
    if let Some(w) = l.natural_frequency {
        if !(w.is_finite() && w > 0.0 && w <= 1e4) {
            return Err(bad("natural_frequency", w, "in (0, 10000] rad/s"));
        }
    }
    for (key, g) in [("kp", &l.kp), ("kd", &l.kd)] {
        if let Some(g) = g {
            if let Some(v) = g.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
                return Err(bad(key, v, "finite and >= 0 (each of the four)"));
            }
        }
    }
    if let Some(dt) = l.dt {
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
            return Err(bad("dt", dt, "in (0, 0.1] s"));
        }
    }
    if let Some(n) = l.substeps {
        if !(1..=1000).contains(&n) {
            return Err(bad("substeps", n, "in 1..=1000"));
        }
    }
    if let Some(n) = l.max_steps {
        if n == 0 {
            return Err(bad("max_steps", n, ">= 1"));
        }
    }
    if let Some(m) = l.payload {
        if !(m.is_finite() && (0.0..=100.0).contains(&m)) {
            return Err(bad("payload", m, "in [0, 100] kg"));
        }
    }
    Ok(())
}
