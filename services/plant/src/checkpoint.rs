//! Plant checkpoints: everything [`crate::Clock`] needs to continue a run bit-exactly, in a
//! versioned JSON file written atomically (write to a temporary file, `fsync`, rename over the
//! old one, `fsync` the folder), so a plant killed at any instant leaves either the previous
//! checkpoint or the new one, never a torn one.
//!
//! A checkpoint is the clock at the start of a step `k` (before `JointState k` goes out) or
//! while step `k` waits for its torque (written when a goal is admitted, so no admitted goal is
//! lost): step, state, the torque held over step `k - 1`, the admitted goals with their
//! admission steps (and the goal messages, as protobuf bytes), what the torque stream said of
//! them, the run's epoch, and the physics it was computed with. A plant resumed from it
//! re-sends `JointState k` (and the Admissions of step `k`) and recomputes every later step:
//! the same bits, because every step is a pure function of the state and the torque, and the
//! torque a pure function of the state and the plans (ARCHITECTURE.md).
//!
//! Format: `{"format": 1, ...}`; a file of another format (a newer build's) is refused with
//! the versions named, never guessed at. The joint lists (`q`, `qd`, `applied`) have the
//! model's `dof` entries (4, or 5 with the rail); a checkpoint of the straight-track 4-DOF model
//! has four entries each and no `track` or `rail` key. No I/O here beyond the file itself.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use wmra_model::chain::Chain;

use crate::params::Params;

/// The checkpoint format this build writes and reads.
pub const FORMAT: u32 = 1;

/// Why a checkpoint could not be written or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a checkpoint this build can parse.
    #[error("checkpoint {path}: not a valid checkpoint: {detail}")]
    Parse {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// The file has another format version.
    #[error("checkpoint {path}: format = {found}, this build reads format {FORMAT} only{hint}")]
    Format {
        /// The file.
        path: String,
        /// Its version.
        found: u64,
        /// A hint (newer build or corrupt file).
        hint: &'static str,
    },
    /// The checkpoint belongs to another run or other physics than the plant's.
    #[error("checkpoint {path}: {field} differs from this plant's ({found} in the checkpoint, {expected} here): refusing to resume a different run")]
    Mismatch {
        /// The file.
        path: String,
        /// What differs (`run`, `physics`, `epoch`).
        field: &'static str,
        /// The checkpoint's value.
        found: String,
        /// The plant's value.
        expected: String,
    },
}

/// An admitted goal in a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavedGoal {
    /// Goal id.
    pub id: u64,
    /// Admission step.
    pub step: u64,
    /// Planner it was addressed to.
    pub planner: String,
    /// The `Goal` message as received, protobuf-encoded.
    pub goal: Vec<u8>,
}

/// What the last accepted torque said of the goals.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavedStatus {
    /// Latest goal id the dynamics service tracks.
    pub latest_goal_id: u64,
    /// Its rejection `(code, reason)`.
    pub rejected: Option<(String, String)>,
    /// Its path is over.
    pub reference_done: bool,
}

/// One checkpoint (numbers round-trip bit-exactly through JSON: `serde_json`'s
/// `float_roundtrip`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// [`FORMAT`].
    pub format: u32,
    /// Run id.
    pub run: String,
    /// The run's epoch (`Header.epoch`): a resumed plant keeps it, so the other services carry on.
    pub epoch: u64,
    /// The step the plant continues at (its state is re-sent first).
    pub step: u64,
    /// The last step published before the checkpoint (goals arriving now are admitted after it).
    pub published: Option<u64>,
    /// Joint positions at `step` (the model's `dof` entries).
    pub q: Vec<f64>,
    /// Joint velocities at `step` (`dof` entries).
    pub qd: Vec<f64>,
    /// The torque held over step `step - 1` (`JointState.applied_tau` of `step`; `dof`
    /// entries).
    pub applied: Option<Vec<f64>>,
    /// Admitted goals, in admission order.
    pub goals: Vec<SavedGoal>,
    /// The goal status of the last accepted torque.
    pub status: SavedStatus,
    /// Goals whose rejection was already reported.
    pub reported: Vec<u64>,
    /// Realtime mode: deadlines missed so far.
    pub missed_deadlines: u64,
    /// Paused by a PAUSE command.
    pub user_paused: bool,
    /// A STOP command arrived.
    pub stop: bool,
    /// The physics the run was computed with ([`physics`]): a resume with other physics is
    /// refused.
    pub physics: String,
}

/// The parameters and model a run's steps depend on, as one string (compared on resume).
///
/// It is JSON: the arm's parameters (`model`), the plant's parameters (the initial state and
/// end stops as integrated, `dof` entries each) and, on a chain other than the straight
/// track, the track's pieces (`track`, when the track is not the straight line along +y0) and
/// the rail (`rail`, with one). The straight-track 4-DOF model has neither key, so its string
/// is the arm's and plant's parameters alone and a checkpoint written with them resumes.
pub fn physics(model: &Chain, params: &Params) -> String {
    #[derive(Serialize)]
    struct Physics {
        /// `Debug` of the model's parameters (f64 `Debug` is the shortest exact form).
        model: String,
        dt: f64,
        substeps: u32,
        mode: crate::params::ClockModeParam,
        initial_q: Vec<f64>,
        initial_qd: Vec<f64>,
        stop_at_rest: bool,
        rest_velocity: f64,
        max_steps: u64,
        torque_bound_factor: f64,
        hold_deceleration: f64,
        end_stops: (Vec<f64>, Vec<f64>),
        /// `Debug` of the track's pieces, unless it is the straight line along +y0.
        #[serde(skip_serializing_if = "Option::is_none")]
        track: Option<String>,
        /// `Debug` of the rail, when there is one.
        #[serde(skip_serializing_if = "Option::is_none")]
        rail: Option<String>,
    }
    let dof = model.dof();
    let list = |v: &[f64]| v.iter().take(dof).copied().collect::<Vec<f64>>();
    let stops = params.end_stops();
    let s = params.initial_state(model);
    let p = Physics {
        model: format!("{:?}", model.model().params()),
        dt: params.dt,
        substeps: params.substeps,
        mode: params.mode,
        initial_q: list(s.q.as_slice()),
        initial_qd: list(s.qd.as_slice()),
        stop_at_rest: params.stop_at_rest,
        rest_velocity: params.rest_velocity,
        max_steps: params.max_steps,
        torque_bound_factor: params.torque_bound_factor,
        hold_deceleration: params.hold_deceleration,
        end_stops: (list(&stops.stiffness), list(&stops.damping)),
        track: (!model.track().is_straight_y()).then(|| format!("{:?}", model.track().pieces())),
        rail: model.rail().map(|r| format!("{r:?}")),
    };
    serde_json::to_string(&p).unwrap_or_default()
}

/// The part of the physics that differs first between two fingerprints ([`physics`]): the
/// track, the rail, or else the model and plant parameters as a whole.
fn physics_field(a: &str, b: &str) -> &'static str {
    let parse = |s: &str| serde_json::from_str::<serde_json::Value>(s).ok();
    let (a, b) = (parse(a), parse(b));
    let part = |v: &Option<serde_json::Value>, k: &str| v.as_ref().and_then(|v| v.get(k)).cloned();
    if part(&a, "track") != part(&b, "track") {
        "physics.track (the model file's [track])"
    } else if part(&a, "rail") != part(&b, "rail") {
        "physics.rail (the model file's [rail])"
    } else {
        "physics (model and plant parameters)"
    }
}

/// The checkpoint file of run `run` in `dir`.
pub fn path_in(dir: &Path, run: &str) -> PathBuf {
    dir.join(format!("{run}.plant.json"))
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Checkpoint {
    /// Write atomically to `path`: a temporary file beside it, `fsync`, rename, `fsync` of the
    /// folder.
    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        let dir = path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "plant.json".into());
        let tmp = dir.join(format!(".{name}.tmp"));
        let bytes = serde_json::to_vec(self).map_err(|e| CheckpointError::Parse {
            path: path.display().to_string(),
            detail: e.to_string(),
        })?;
        {
            let mut f = std::fs::File::create(&tmp).map_err(io_err(&tmp))?;
            f.write_all(&bytes).map_err(io_err(&tmp))?;
            f.sync_all().map_err(io_err(&tmp))?;
        }
        std::fs::rename(&tmp, path).map_err(io_err(path))?;
        // The rename itself is durable once the folder is synced.
        if let Ok(d) = std::fs::File::open(dir) {
            d.sync_all().map_err(io_err(dir))?;
        }
        Ok(())
    }

    /// Read `path`; `Ok(None)` when there is no such file. Another format is refused.
    pub fn read(path: &Path) -> Result<Option<Self>, CheckpointError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(path)(e)),
        };
        Self::parse(&text, path).map(Some)
    }

    /// Parse checkpoint text (`path` names it in errors): the format is checked first.
    pub fn parse(text: &str, path: &Path) -> Result<Self, CheckpointError> {
        let p = || path.display().to_string();
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| CheckpointError::Parse {
                path: p(),
                detail: e.to_string(),
            })?;
        let found = value.get("format").and_then(serde_json::Value::as_u64);
        match found {
            Some(v) if v == u64::from(FORMAT) => {}
            Some(v) => {
                return Err(CheckpointError::Format {
                    path: p(),
                    found: v,
                    hint: if v > u64::from(FORMAT) {
                        " (written by a newer build: resume it with that build)"
                    } else {
                        " (not a format any build wrote)"
                    },
                })
            }
            None => {
                return Err(CheckpointError::Parse {
                    path: p(),
                    detail: "no unsigned integer field `format`".into(),
                })
            }
        }
        serde_json::from_value(value).map_err(|e| CheckpointError::Parse {
            path: p(),
            detail: e.to_string(),
        })
    }

    /// Check that this checkpoint continues the run `run` with the given physics (and epoch,
    /// when one is imposed).
    pub fn check(
        &self,
        path: &Path,
        run: &str,
        physics: &str,
        epoch: Option<u64>,
    ) -> Result<(), CheckpointError> {
        let mismatch = |field, found: String, expected: String| CheckpointError::Mismatch {
            path: path.display().to_string(),
            field,
            found,
            expected,
        };
        if self.run != run {
            return Err(mismatch("run", self.run.clone(), run.to_string()));
        }
        if self.physics != physics {
            return Err(mismatch(
                physics_field(&self.physics, physics),
                self.physics.clone(),
                physics.to_string(),
            ));
        }
        if let Some(e) = epoch {
            if e != self.epoch {
                return Err(mismatch("epoch", self.epoch.to_string(), e.to_string()));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            format: FORMAT,
            run: "r".into(),
            epoch: 42,
            step: 1000,
            published: Some(999),
            q: vec![0.1, 1.0 / 3.0, std::f64::consts::PI, 5e-324],
            qd: vec![-0.0, 1e-300, 2.5, -7.123456789012345],
            applied: Some(vec![0.1 + 0.2, 1e308, -1e-308, 0.0]),
            goals: vec![SavedGoal {
                id: 1,
                step: 0,
                planner: "default".into(),
                goal: vec![1, 2, 3],
            }],
            status: SavedStatus::default(),
            reported: vec![],
            missed_deadlines: 0,
            user_paused: false,
            stop: false,
            physics: physics(&Chain::default(), &Params::default()),
        }
    }

    fn bits(a: &[f64]) -> Vec<u64> {
        a.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn a_checkpoint_round_trips_bit_exactly_and_atomically() {
        let dir = std::env::temp_dir().join(format!("wmra-ckpt-{}", std::process::id()));
        let path = path_in(&dir, "r");
        let c = sample();
        c.write(&path).expect("write");
        let back = Checkpoint::read(&path).expect("read").expect("there");
        assert_eq!(bits(&back.q), bits(&c.q));
        assert_eq!(bits(&back.qd), bits(&c.qd));
        assert_eq!(
            back.applied.as_deref().map(bits),
            c.applied.as_deref().map(bits)
        );
        assert_eq!(back, c);
        // No temporary file is left behind.
        let names: Vec<String> = std::fs::read_dir(&dir)
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["r.plant.json".to_string()]);
        assert!(Checkpoint::read(&dir.join("none.json"))
            .expect("absent is fine")
            .is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn another_format_or_run_or_physics_is_refused_naming_it() {
        let p = Path::new("x.plant.json");
        let mut v = serde_json::to_value(sample()).expect("json");
        v["format"] = serde_json::json!(2);
        let e = Checkpoint::parse(&v.to_string(), p).expect_err("newer");
        let msg = e.to_string();
        assert!(
            msg.contains("format = 2") && msg.contains("format 1") && msg.contains("newer build"),
            "{msg}"
        );
        v["format"] = serde_json::json!(0);
        assert!(Checkpoint::parse(&v.to_string(), p).is_err());
        let e = Checkpoint::parse("{\"step\": 3}", p).expect_err("no format");
        assert!(e.to_string().contains("format"), "{e}");
        let e = Checkpoint::parse("{\"format\": 1, \"bogus\": 1}", p).expect_err("unknown field");
        assert!(e.to_string().contains("not a valid checkpoint"), "{e}");

        let c = sample();
        let phys = physics(&Chain::default(), &Params::default());
        c.check(p, "r", &phys, None).expect("same run");
        c.check(p, "r", &phys, Some(42)).expect("same epoch");
        let e = c.check(p, "other", &phys, None).expect_err("run");
        assert!(e.to_string().contains("run differs"), "{e}");
        let slow = Params {
            dt: 0.002,
            ..Params::default()
        };
        let e = c
            .check(p, "r", &physics(&Chain::default(), &slow), None)
            .expect_err("dt");
        assert!(e.to_string().contains("physics"), "{e}");
        let e = c.check(p, "r", &phys, Some(7)).expect_err("epoch");
        assert!(e.to_string().contains("epoch"), "{e}");
    }
}
