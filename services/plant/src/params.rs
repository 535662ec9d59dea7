//! The plant's parameters (a TOML file; every key optional) and their validation.

use serde::{Deserialize, Serialize};
use wmra_bus::{ParamsError, ServiceParams};
use wmra_model::chain::integrator::{ChainEndStops, ChainState};
use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::{Vector5, NDOF};

/// The documented home pose `[theta1, theta2, theta3, y_b]` = [90°, 45°, 90°, 0 m]: the arm
/// folded over its turntable, turned to the middle of theta1's range (largest margin to both
/// limits), the carriage at the start of the track. The default `initial_q` on the
/// straight track; on another chain see [`home`].
pub const HOME: [f64; NDOF] = [
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_2,
    0.0,
];

/// Clock modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ClockModeParam {
    /// Step k+1 only once the torque for step k is there: deterministic.
    Lockstep,
    /// Paced to the wall clock, zero-order hold of the latest torque.
    Realtime,
}

/// What a realtime run does once it falls more than `max_lag` behind the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum OverrunParam {
    /// End the run, `success=false`, naming the lag and the step.
    Fail,
    /// Go on in lockstep from that step (deterministic and unpaced from there), saying so
    /// in a `realtime_overrun` Event and in the run's final reason.
    Lockstep,
}

/// When the plant starts stepping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum StartParam {
    /// As soon as a dynamics service is alive (holding the initial pose).
    Immediately,
    /// Once the first goal is admitted (it takes effect at step 0).
    OnGoal,
}

/// Plant parameters. SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Control period, s: one JointState / TorqueCommand exchange per period. (0, 0.1].
    pub dt: f64,
    /// RK4 sub-steps per control period, torque held over all of them. 1..=1000.
    pub substeps: u32,
    /// Clock mode.
    pub mode: ClockModeParam,
    /// Realtime: wall seconds a step may be completed behind its schedule
    /// (`start + (k + 1) dt`) before `on_overrun` applies. (0, 3600]; default 0.1.
    pub max_lag: f64,
    /// Realtime: what happens past `max_lag`.
    pub on_overrun: OverrunParam,
    /// When to start.
    pub start: StartParam,
    /// Initial joint position, q order (rad, rad, rad, m, and m for `z_b` with the rail):
    /// exactly the model's `dof` entries, each within its limit. Absent: [`home`] (the 4-DOF
    /// [`HOME`] on the straight track).
    pub initial_q: Option<Vec<f64>>,
    /// Initial joint velocity: exactly `dof` finite entries. Absent: at rest.
    pub initial_qd: Option<Vec<f64>>,
    /// Finish once every admitted goal's path has ended and the arm is at rest.
    pub stop_at_rest: bool,
    /// At rest: every |qd_i| at most this (rad/s, m/s). > 0.
    pub rest_velocity: f64,
    /// At rest, a goal is reached when the tool is at most this far from its target (m);
    /// farther, the run ends with `success=false`, the goal missed. (0, 1].
    pub goal_tolerance: f64,
    /// Safety bound on the number of steps of a run. >= 1.
    pub max_steps: u64,
    /// Wall seconds without a torque before the state is re-sent. (0, 3600].
    pub peer_timeout: f64,
    /// Wall seconds to wait for a dynamics service at start. (0, 86400].
    pub startup_timeout: f64,
    /// Wall seconds one step may wait for its torque in all (re-sending the state every
    /// `peer_timeout`, or paused while no dynamics service is alive) before the run is
    /// abandoned: `run_abandoned` Event, `ClockStatus FINISHED success=false`. (0, 86400].
    pub step_timeout: f64,
    /// Wall seconds a goal waits for the liveliness token of the planner it names before it
    /// is refused (`goal_refused`, listing the planners alive); the clock keeps going
    /// meanwhile. (0, 3600].
    pub planner_timeout: f64,
    /// A torque is absurd (refused, safe hold) beyond this multiple of the effort limits. >= 1.
    pub torque_bound_factor: f64,
    /// Safe hold: gravity compensation plus a deceleration of every coordinate at this rate, 1/s.
    pub hold_deceleration: f64,
    /// Services (by name, e.g. `"bridge"`) that must be alive, as seen by the plant, before it
    /// starts stepping — so that a recorder misses no step. The dynamics service always is.
    pub wait_for: Vec<String>,
    /// End-stop stiffness override, q order, exactly `dof` entries (default:
    /// `ChainEndStops::default()`: the 4-DOF `EndStops::default()` for the first four, the
    /// rail's 5e5 N/m for `z_b`).
    pub end_stop_stiffness: Option<Vec<f64>>,
    /// End-stop damping override, q order, exactly `dof` entries (default: the 4-DOF model's for
    /// the first four, the rail's 700 N·s/m).
    pub end_stop_damping: Option<Vec<f64>>,
    /// Write a checkpoint into this folder (`<run>.plant.json`) every `checkpoint_every` steps
    /// and at every admission (`wmra plant --checkpoint DIR`).
    pub checkpoint_dir: Option<std::path::PathBuf>,
    /// Continue from the checkpoint in `checkpoint_dir` when there is one (`--resume DIR`):
    /// the same epoch, step, state and goals; the steps after it come out bit-identical.
    /// Without one the run starts afresh (so one command line serves the first start and every
    /// restart).
    pub resume: bool,
    /// Steps between checkpoints. 1..=10^9; default 1000 (1 s of sim time at 1 kHz: a resumed
    /// plant recomputes at most that many steps).
    pub checkpoint_every: u64,
    /// Steps the `state/history` queryable holds for a recorder that restarts or is cut off.
    /// 1..=10^7; default 60 000 (a minute at 1 kHz, about 15 MB).
    pub history_steps: u64,
    /// Wall seconds the plant, once the run is over, keeps serving its history at most while a
    /// service of `wait_for` is not done with the run (a bridge: until it says its record is
    /// complete; another service: until it is alive), so a recorder that was cut off or
    /// restarted can fetch the end of the run. [0, 3600]; default 10.
    pub history_linger: f64,
    /// Faults the plant injects itself (drops and delays of its state or of the torque it
    /// receives, by step), from `--faults FILE.toml` ([`crate::faults`]); set in code.
    #[serde(skip)]
    pub faults: Vec<crate::faults::Fault>,
    /// Run generation announced in every message of the run (`Header.epoch`); `None` (the
    /// default, and always from a file): from the wall clock at start, so each run on a run
    /// id differs from the last. Set it in code for a reproducible epoch.
    #[serde(skip)]
    pub epoch: Option<u64>,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            dt: 0.001,
            substeps: 1,
            mode: ClockModeParam::Lockstep,
            max_lag: 0.1,
            on_overrun: OverrunParam::Fail,
            start: StartParam::Immediately,
            initial_q: None,
            initial_qd: None,
            stop_at_rest: false,
            rest_velocity: 1e-4,
            goal_tolerance: 1e-3,
            max_steps: 10_000_000,
            peer_timeout: 1.0,
            startup_timeout: 30.0,
            step_timeout: 600.0,
            planner_timeout: 1.0,
            torque_bound_factor: 10.0,
            hold_deceleration: 20.0,
            wait_for: Vec::new(),
            end_stop_stiffness: None,
            end_stop_damping: None,
            checkpoint_dir: None,
            resume: false,
            checkpoint_every: 1000,
            history_steps: 60_000,
            history_linger: 10.0,
            faults: Vec::new(),
            epoch: None,
        }
    }
}

fn bad(field: &str, value: impl std::fmt::Display, bound: &str) -> ParamsError {
    Params::invalid(field, value, bound)
}

fn in_range(field: &str, v: f64, lo_open: f64, hi: f64) -> Result<(), ParamsError> {
    Params::in_range(field, v, lo_open, hi)
}

impl ServiceParams for Params {
    const SERVICE: &'static str = "plant";

    /// Check every bound (the initial pose against the model's limits; every joint list has
    /// the model's `dof` entries).
    fn validate(&self, model: &Chain) -> Result<(), ParamsError> {
        in_range("dt", self.dt, 0.0, 0.1)?;
        if !(1..=1000).contains(&self.substeps) {
            return Err(bad("substeps", self.substeps, "in 1..=1000"));
        }
        for (name, list) in [
            ("initial_q", &self.initial_q),
            ("initial_qd", &self.initial_qd),
        ] {
            dof_entries(model, name, list.as_deref())?;
        }
        let q = self.initial_q(model);
        let qd = self.initial_qd(model);
        let limits = model.position_limits();
        for (i, name) in model.joint_names().iter().enumerate() {
            let r = limits[i];
            let v = q[i];
            if !v.is_finite() || !r.contains(v, 0.0) {
                return Err(bad(
                    &format!("initial_q[{i}] ({name})"),
                    v,
                    &format!("within the limit [{}, {}]", r.min, r.max),
                ));
            }
            let w = qd[i];
            if !w.is_finite() {
                return Err(bad(&format!("initial_qd[{i}]"), w, "finite"));
            }
        }
        in_range("rest_velocity", self.rest_velocity, 0.0, 1e3)?;
        in_range("goal_tolerance", self.goal_tolerance, 0.0, 1.0)?;
        if self.max_steps == 0 {
            return Err(bad("max_steps", 0, ">= 1"));
        }
        in_range("peer_timeout", self.peer_timeout, 0.0, 3600.0)?;
        in_range("max_lag", self.max_lag, 0.0, 3600.0)?;
        in_range("startup_timeout", self.startup_timeout, 0.0, 86400.0)?;
        in_range("planner_timeout", self.planner_timeout, 0.0, 3600.0)?;
        in_range("step_timeout", self.step_timeout, 0.0, 86400.0)?;
        if !(1..=1_000_000_000).contains(&self.checkpoint_every) {
            return Err(bad(
                "checkpoint_every",
                self.checkpoint_every,
                "in 1..=1000000000 steps",
            ));
        }
        if !(1..=10_000_000).contains(&self.history_steps) {
            return Err(bad(
                "history_steps",
                self.history_steps,
                "in 1..=10000000 steps",
            ));
        }
        if !(self.history_linger.is_finite() && (0.0..=3600.0).contains(&self.history_linger)) {
            return Err(bad("history_linger", self.history_linger, "in [0, 3600] s"));
        }
        if self.resume && self.checkpoint_dir.is_none() {
            return Err(bad(
                "resume",
                true,
                "set only with checkpoint_dir (the folder to resume from)",
            ));
        }
        if self.epoch == Some(0) {
            return Err(bad("epoch", 0, "non-zero"));
        }
        if !(self.torque_bound_factor.is_finite() && self.torque_bound_factor >= 1.0) {
            return Err(bad(
                "torque_bound_factor",
                self.torque_bound_factor,
                ">= 1 and finite",
            ));
        }
        if !(self.hold_deceleration.is_finite() && self.hold_deceleration >= 0.0) {
            return Err(bad(
                "hold_deceleration",
                self.hold_deceleration,
                ">= 0 and finite",
            ));
        }
        for (i, name) in self.wait_for.iter().enumerate() {
            if wmra_proto::topics::validate_name(name).is_err() {
                return Err(bad(
                    &format!("wait_for[{i}]"),
                    format!("{name:?}"),
                    "a service name of [A-Za-z0-9_-]",
                ));
            }
        }
        for (name, arr) in [
            ("end_stop_stiffness", &self.end_stop_stiffness),
            ("end_stop_damping", &self.end_stop_damping),
        ] {
            dof_entries(model, name, arr.as_deref())?;
            if let Some(a) = arr {
                for (i, v) in a.iter().enumerate() {
                    if !(v.is_finite() && *v >= 0.0) {
                        return Err(bad(&format!("{name}[{i}]"), v, ">= 0 and finite"));
                    }
                }
            }
        }
        Ok(())
    }
}

/// A joint list given for `key` must have the model's `dof` entries (absent is fine).
fn dof_entries(model: &Chain, key: &str, list: Option<&[f64]>) -> Result<(), ParamsError> {
    let dof = model.dof();
    match list {
        Some(v) if v.len() != dof => Err(bad(
            key,
            format!("{v:?}"),
            &format!(
                "{dof} entries: the model has {dof} DOF [{}]",
                model.joint_names().join(", ")
            ),
        )),
        _ => Ok(()),
    }
}

/// A joint list of `dof` entries as a 5-vector: slots `0..dof` from `list` where it has them,
/// else from `default`; slot 4 is 0 at 4 DOF.
fn joints(dof: usize, list: Option<&[f64]>, default: &Vector5<f64>) -> Vector5<f64> {
    let mut out = Vector5::zeros();
    for i in 0..dof {
        out[i] = list.and_then(|l| l.get(i)).copied().unwrap_or(default[i]);
    }
    out
}

/// The default initial pose on `chain`. On the straight track (no rail) it is [`HOME`]
/// as it stands. On any other chain it is HOME's arm angles, with `s` = HOME's `y_b` (0 m)
/// clamped into the track's range (`limits.track_m`, else `[0, L]`) and, with the rail,
/// `z_b` = 0 m clamped into the rail's range (`rail.z_m`).
pub fn home(chain: &Chain) -> Vector5<f64> {
    let mut q = Vector5::new(HOME[0], HOME[1], HOME[2], HOME[3], 0.0);
    if !chain.is_straight() {
        let lim = chain.position_limits();
        q[S] = q[S].clamp(lim[S].min, lim[S].max);
        if chain.dof() > Z_B {
            q[Z_B] = q[Z_B].clamp(lim[Z_B].min, lim[Z_B].max);
        }
    }
    q
}

impl Params {
    /// The initial position on `chain`: `initial_q`, or [`home`] when absent. (Slots `0..dof`;
    /// parameters that did not validate against `chain` fill what `initial_q` lacks from the
    /// default.)
    pub fn initial_q(&self, chain: &Chain) -> Vector5<f64> {
        joints(chain.dof(), self.initial_q.as_deref(), &home(chain))
    }

    /// The initial velocity on `chain`: `initial_qd`, or at rest when absent.
    pub fn initial_qd(&self, chain: &Chain) -> Vector5<f64> {
        joints(chain.dof(), self.initial_qd.as_deref(), &Vector5::zeros())
    }

    /// The state the run starts in on `chain`.
    pub fn initial_state(&self, chain: &Chain) -> ChainState {
        ChainState {
            q: self.initial_q(chain),
            qd: self.initial_qd(chain),
        }
    }

    /// The end stops to integrate with: `ChainEndStops::default()` with the entries of
    /// `end_stop_stiffness` / `end_stop_damping` over the first ones (the model's `dof`, once
    /// validated).
    pub fn end_stops(&self) -> ChainEndStops {
        let mut s = ChainEndStops::default();
        for (dst, src) in [
            (&mut s.stiffness, &self.end_stop_stiffness),
            (&mut s.damping, &self.end_stop_damping),
        ] {
            if let Some(v) = src {
                for (d, x) in dst.iter_mut().zip(v) {
                    *d = *x;
                }
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Params::default()
            .validate(&Chain::default())
            .expect("defaults validate");
    }

    #[test]
    fn errors_name_field_and_bound() {
        let m = Chain::default();
        let e = Params::parse("dt = 0.5").expect("parses").validate(&m);
        let msg = e.expect_err("dt too large").to_string();
        assert!(
            msg.contains("dt = 0.5") && msg.contains("(0, 0.1]"),
            "{msg}"
        );
        let e = Params::parse("initial_q = [0.0, 0.0, 0.0, 0.0]")
            .expect("parses")
            .validate(&m)
            .expect_err("theta3 = 0 is below its 10 deg limit");
        assert!(e.to_string().contains("initial_q[2] (theta3)"), "{e}");
        let e = Params::parse("substeps = 0")
            .expect("parses")
            .validate(&m)
            .expect_err("zero substeps");
        assert!(e.to_string().contains("1..=1000"), "{e}");
        for bad in [
            "goal_tolerance = 0.0",
            "goal_tolerance = 2.0",
            "goal_tolerance = nan",
        ] {
            let e = Params::parse(bad)
                .expect("parses")
                .validate(&m)
                .expect_err(bad);
            assert!(
                e.to_string().contains("goal_tolerance") && e.to_string().contains("(0, 1]"),
                "{e}"
            );
        }
        assert!(
            Params::parse("dtt = 1").is_err(),
            "unknown keys are refused"
        );
        assert!(Params::parse("mode = \"fast\"").is_err());
    }

    /// A chain round a corner with the rail, its ranges excluding HOME's y_b = 0 and z_b = 0.
    fn offset_rail() -> Chain {
        Chain::from_toml_str(
            r#"
[limits]
track_m = [0.2, 0.4]
[[track.segment]]
kind = "line"
from = [0.0, 0.0]
to = [0.0, 0.3]
[[track.segment]]
kind = "arc"
center = [-0.1, 0.3]
radius = 0.1
from_deg = 0.0
sweep_deg = 90.0
[rail]
z_m = [0.1, 0.3]
"#,
        )
        .expect("a valid model")
    }

    #[test]
    fn the_default_start_is_home_clamped_into_the_chains_ranges() {
        let straight = Chain::default();
        let h = Vector5::new(HOME[0], HOME[1], HOME[2], HOME[3], 0.0);
        assert_eq!(home(&straight), h, "HOME on the straight track");
        let c = offset_rail();
        assert_eq!(c.dof(), 5);
        let q = home(&c);
        assert_eq!(q, Vector5::new(HOME[0], HOME[1], HOME[2], 0.2, 0.1));
        let p = Params::default();
        p.validate(&c).expect("the default start validates");
        assert_eq!(p.initial_state(&c), ChainState::at_rest(q));
    }

    #[test]
    fn joint_lists_have_the_models_dof_entries() {
        let four = Chain::default();
        let five = offset_rail();
        let e = Params::parse("initial_q = [1.5, 0.7, 1.5, 0.0, 0.0]")
            .expect("parses")
            .validate(&four)
            .expect_err("5 entries at 4 DOF")
            .to_string();
        assert!(
            e.contains("initial_q = [1.5, 0.7, 1.5, 0.0, 0.0] is invalid")
                && e.contains("4 entries: the model has 4 DOF [theta1, theta2, theta3, y_b]"),
            "{e}"
        );
        let e = Params::parse("initial_qd = [0.0, 0.0, 0.0, 0.0]")
            .expect("parses")
            .validate(&five)
            .expect_err("4 entries at 5 DOF")
            .to_string();
        assert!(
            e.contains("initial_qd =")
                && e.contains("the model has 5 DOF [theta1, theta2, theta3, s, z_b]"),
            "{e}"
        );
        for key in ["end_stop_stiffness", "end_stop_damping"] {
            let e = Params::parse(&format!("{key} = [1.0, 2.0, 3.0, 4.0]"))
                .expect("parses")
                .validate(&five)
                .expect_err("4 entries at 5 DOF")
                .to_string();
            assert!(
                e.contains(&format!("{key} =")) && e.contains("5 DOF"),
                "{e}"
            );
            let e = Params::parse(&format!("{key} = [1.0, 2.0, 3.0, 4.0, -5.0]"))
                .expect("parses")
                .validate(&five)
                .expect_err("negative")
                .to_string();
            assert!(e.contains(&format!("{key}[4] = -5")), "{e}");
        }
        let p = Params::parse(
            "end_stop_stiffness = [1.0, 2.0, 3.0, 4.0, 5.0]\nend_stop_damping = [0.1, 0.2, 0.3, 0.4, 0.5]",
        )
        .expect("parses");
        p.validate(&five).expect("5 entries at 5 DOF");
        let s = p.end_stops();
        assert_eq!(
            (s.stiffness, s.damping),
            ([1.0, 2.0, 3.0, 4.0, 5.0], [0.1, 0.2, 0.3, 0.4, 0.5])
        );
        // At 4 DOF the four entries are the ones given, the unused fifth the default.
        let p = Params::parse("end_stop_stiffness = [1.0, 2.0, 3.0, 4.0]").expect("parses");
        p.validate(&four).expect("4 entries at 4 DOF");
        let d = ChainEndStops::default();
        assert_eq!(
            p.end_stops().stiffness,
            [1.0, 2.0, 3.0, 4.0, d.stiffness[4]]
        );
        assert_eq!(p.end_stops().damping, d.damping);
        let e = Params::parse("initial_q = [1.5, 0.7, 1.5, 0.6, 0.2]")
            .expect("parses")
            .validate(&five)
            .expect_err("s beyond track_m")
            .to_string();
        assert!(
            e.contains("initial_q[3] (s) = 0.6") && e.contains("[0.2, 0.4]"),
            "{e}"
        );
    }
}
