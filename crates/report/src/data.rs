//! What the report is made from: plain data gathered by the caller (the `wmra report` command
//! runs the model and the co-simulation and hands the results in here).
//!
//! Units are SI throughout: positions `[theta1, theta2, theta3, y_b]` in rad, rad, rad, m;
//! generalised forces `[tau1, tau2, tau3, F4]` in N·m, N·m, N·m, N; tool positions in frame 0, m.

use wmra_model::workspace::{WorkspaceMap, WorkspaceSettings};
use wmra_model::{Model, Range, Vector3, Vector4};

use crate::ReportError;

/// A time series of the arm: its state and the generalised forces acting on it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Sim time, s, increasing.
    pub t: Vec<f64>,
    /// Joint positions (rad, rad, rad, m).
    pub q: Vec<Vector4<f64>>,
    /// Generalised forces `[tau1, tau2, tau3 (N·m), F4 (N)]`.
    pub tau: Vec<Vector4<f64>>,
    /// Tool position in frame 0, m.
    pub tool: Vec<Vector3<f64>>,
}

impl Trace {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Same length in every field, at least two samples, every value finite, time increasing.
    pub fn validate(&self, what: &str) -> Result<(), ReportError> {
        let bad = |message: String| ReportError::Input {
            what: what.to_string(),
            message,
        };
        let n = self.t.len();
        if n < 2 {
            return Err(bad(format!("has {n} samples, needs at least 2")));
        }
        for (name, len) in [
            ("q", self.q.len()),
            ("tau", self.tau.len()),
            ("tool", self.tool.len()),
        ] {
            if len != n {
                return Err(bad(format!("{name} has {len} samples, t has {n}")));
            }
        }
        for k in 0..n {
            let finite = self.t[k].is_finite()
                && self.q[k].iter().all(|v| v.is_finite())
                && self.tau[k].iter().all(|v| v.is_finite())
                && self.tool[k].iter().all(|v| v.is_finite());
            if !finite {
                return Err(bad(format!("sample {k} (t = {}) is not finite", self.t[k])));
            }
            if k > 0 && self.t[k] <= self.t[k - 1] {
                return Err(bad(format!(
                    "time does not increase at sample {k}: {} after {}",
                    self.t[k],
                    self.t[k - 1]
                )));
            }
        }
        Ok(())
    }
}

/// A co-simulation run, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRun {
    /// Every plant step: the state and the torque the dynamics service commanded for it.
    pub trace: Trace,
    /// The plant finished as asked (goal reached, at rest).
    pub success: bool,
    /// The plant's reason for ending.
    pub reason: String,
    /// Distance from the final tool position to the goal, m.
    pub final_tool_error: f64,
    /// Plant steps.
    pub steps: u64,
    /// File name of the JSON-lines record, relative to the report folder, if one was kept.
    pub record_file: Option<String>,
}

/// One tool motion Pos1 → Pos2 (Fig. 7-12): the plan and, when it was run, the co-simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short key used in file names and numbers.json, e.g. `paper` or `limits`.
    pub key: String,
    /// One-line title, e.g. "Paper's example (limits off)".
    pub title: String,
    /// Markdown paragraph: what was run and why.
    pub description: String,
    /// The Table 2 limits were on (IK, planner and plant).
    pub limits: bool,
    /// Start pose (rad, m).
    pub start_q: Vector4<f64>,
    /// End pose chosen by the planner (rad, m).
    pub target_q: Vector4<f64>,
    /// Motion duration, s.
    pub duration: f64,
    /// The planned path sampled at the plant period, with the inverse dynamics along it.
    pub planned: Trace,
    /// The co-simulation of the same goal.
    pub simulated: Option<SimRun>,
}

/// Eq. 35-36 checked against the model's limits.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCheck {
    /// `Pos1` or `Pos2`.
    pub name: String,
    /// The paper's point, frame 0, m.
    pub target: Vector3<f64>,
    /// The track positions from which it is reachable within every limit (track included).
    pub feasible_in_limits: Vec<Range>,
    /// The track positions (anywhere on the line) from which it is reachable, limits off.
    pub feasible_no_limits: Vec<Range>,
    /// The IK with the limits on and the default track policy: the pose, or the error text.
    pub in_limits: Result<Vector4<f64>, String>,
    /// The IK with the limits off (the paper's branch), if reachable at all.
    pub no_limits: Option<Vector4<f64>>,
}

/// The paper's closing claim put to the test: the same tool task with the track moving and on
/// a fixed base. All three traces share one time grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Markdown paragraph: the task and how each variant solves it.
    pub description: String,
    /// Tool start, frame 0, m.
    pub from: Vector3<f64>,
    /// Tool goal, frame 0, m.
    pub to: Vector3<f64>,
    /// Motion duration, s.
    pub duration: f64,
    /// Fixed base (`y_b` held): the inverse dynamics along its plan.
    pub fixed: Trace,
    /// Track moving: the inverse dynamics along its plan.
    pub track: Trace,
    /// The track variant's arm joint motion with the carriage held still (`y_b`, its velocity
    /// and acceleration frozen at the start): `track - carriage_still` is what the carriage's
    /// motion itself costs the arm.
    pub carriage_still: Trace,
}

/// The workspace maps of Fig. 4-6 (`wmra_model::workspace::maps`) and how they were made.
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    /// `xz_plane`, `along_track`, `full`, `full_fixed_base`.
    pub maps: Vec<WorkspaceMap>,
    /// Their resolution.
    pub settings: WorkspaceSettings,
}

impl Workspace {
    /// The map called `name`.
    pub fn map(&self, name: &str) -> Result<&WorkspaceMap, ReportError> {
        self.maps
            .iter()
            .find(|m| m.name == name)
            .ok_or_else(|| ReportError::Input {
                what: "workspace".to_string(),
                message: format!("map {name:?} is missing"),
            })
    }
}

/// One row of the page's parameter table.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Name.
    pub name: String,
    /// Value with its unit.
    pub value: String,
    /// Where it comes from or what it means.
    pub note: String,
}

impl Param {
    /// A row.
    pub fn new(name: impl Into<String>, value: impl Into<String>, note: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            value: value.into(),
            note: note.into(),
        }
    }
}

/// Everything the report shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The model (Table 1/2 geometry and limits, inertias).
    pub model: Model,
    /// Where the model came from, e.g. "default (Table 2)" or a file name.
    pub model_source: String,
    /// The command line that produced the report.
    pub command: String,
    /// Run settings (plant period, gains, planner) for the parameter table.
    pub parameters: Vec<Param>,
    /// Fig. 4-6.
    pub workspace: Workspace,
    /// Eq. 35-36 against Table 2.
    pub checks: Vec<PointCheck>,
    /// Fig. 7-12, one per motion (the paper's and the one within limits).
    pub scenarios: Vec<Scenario>,
    /// The "no extra cost in terms of arm torques" test, when its task is reachable.
    pub comparison: Option<Comparison>,
    /// Extra remarks for the page (Markdown, one bullet each).
    pub notes: Vec<String>,
    /// The paper's future work: the track round the chair and the rail (absent: not shown).
    pub future: Option<Future>,
}

impl Report {
    /// Check every trace.
    pub fn validate(&self) -> Result<(), ReportError> {
        for s in &self.scenarios {
            s.planned.validate(&format!("scenario {} planned", s.key))?;
            if let Some(sim) = &s.simulated {
                sim.trace
                    .validate(&format!("scenario {} simulated", s.key))?;
            }
            if s.key.is_empty() || !s.key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(ReportError::Input {
                    what: "scenario key".to_string(),
                    message: format!("{:?} must be non-empty ASCII letters, digits or _", s.key),
                });
            }
        }
        if let Some(c) = &self.comparison {
            c.fixed.validate("comparison fixed")?;
            c.track.validate("comparison track")?;
            c.carriage_still.validate("comparison carriage_still")?;
            if c.fixed.len() != c.track.len() || c.track.len() != c.carriage_still.len() {
                return Err(ReportError::Input {
                    what: "comparison".to_string(),
                    message: format!(
                        "traces differ in length: fixed {}, track {}, carriage_still {}",
                        c.fixed.len(),
                        c.track.len(),
                        c.carriage_still.len()
                    ),
                });
            }
        }
        for name in ["xz_plane", "along_track", "full", "full_fixed_base"] {
            self.workspace.map(name)?;
        }
        if let Some(f) = &self.future {
            if f.rows.is_empty() || f.track.len() < 2 {
                return Err(ReportError::Input {
                    what: "future".to_string(),
                    message: "needs at least one workspace row and a track of 2 points or more"
                        .to_string(),
                });
            }
            if let Some(c) = &f.corner {
                if c.t.len() != c.simulated_tool.len() || c.t.len() != c.carriage.len() {
                    return Err(ReportError::Input {
                        what: "future.corner".to_string(),
                        message: format!(
                            "traces differ in length: t {}, tool {}, carriage {}",
                            c.t.len(),
                            c.simulated_tool.len(),
                            c.carriage.len()
                        ),
                    });
                }
            }
        }
        Ok(())
    }
}

/// One configuration of the chain's workspace table.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachRow {
    /// Short key, e.g. `round_rail`.
    pub key: String,
    /// What it is, e.g. "around the chair + rail".
    pub name: String,
    /// Reachable volume, m³.
    pub volume_m3: f64,
    /// Lowest and highest reachable cube centre, m.
    pub z_range: [f64; 2],
    /// Reachable area of the floor plane, m².
    pub floor_area_m2: f64,
    /// How the mouth is reached: `Ok((s, z_b))` or the reason it is not.
    pub mouth: Result<(f64, f64), String>,
}

/// The co-simulated run round the chair's front corner.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerRun {
    /// The command line that reproduces it.
    pub command: String,
    /// The goal, frame 0, m.
    pub goal: Vector3<f64>,
    /// Arc length at the start and at the end, m.
    pub s: [f64; 2],
    /// Sim time per sample, s.
    pub t: Vec<f64>,
    /// Planned tool positions (the trajectory through the forward kinematics).
    pub planned_tool: Vec<Vector3<f64>>,
    /// Tool positions of the co-simulation (from its record).
    pub simulated_tool: Vec<Vector3<f64>>,
    /// The carriage's path (the track point at each simulated `s`).
    pub carriage: Vec<Vector3<f64>>,
    /// Distance of the final tool position from the goal, m.
    pub final_error_m: f64,
    /// The record file, relative to the report folder.
    pub record_file: Option<String>,
}

/// The paper's future work (Fig. 13 and the Z-rail paragraph): the track round the chair, the
/// rail, their workspace and a run round a corner.
#[derive(Debug, Clone, PartialEq)]
pub struct Future {
    /// The model file of the track round the chair, as given to `wmra run --model`.
    pub model_file: String,
    /// Height of the floor, frame 0, m.
    pub floor_z: f64,
    /// The user's mouth, frame 0, m.
    pub mouth: Vector3<f64>,
    /// The rail's range, m.
    pub rail: [f64; 2],
    /// The shoulder's height above the base (Table 2's d1), m.
    pub d1: f64,
    /// The track's length, m.
    pub track_length: f64,
    /// The track's centre line, sampled, frame 0 (z = 0).
    pub track: Vec<Vector3<f64>>,
    /// Side of the measuring cubes, m.
    pub cell: f64,
    /// The table, fixed base first.
    pub rows: Vec<ReachRow>,
    /// Reachable cube centres per row key (for the figures).
    pub clouds: Vec<(String, Vec<Vector3<f64>>)>,
    /// The run round the front-right corner (absent with `--no-sim`).
    pub corner: Option<CornerRun>,
}

impl Future {
    /// The cloud of row `key` (empty when absent).
    pub fn cloud(&self, key: &str) -> &[Vector3<f64>] {
        self.clouds
            .iter()
            .find(|(k, _)| k == key)
            .map_or(&[][..], |(_, v)| v.as_slice())
    }
}
