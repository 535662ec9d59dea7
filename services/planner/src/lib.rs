//! `wmra-planner`: the planner service. It answers each `Admission` addressed to its name (a
//! goal admitted by the plant, with the state it takes effect at) with a joint trajectory
//! starting at the admission step, published as a `PlanResult` on its own key `plan/<name>`
//! (or a rejection naming the joint and bound), and keeps every result of the run in the
//! queryable `plan/history/<name>` for a restarted dynamics service and a late bridge.
//!
//! Modules:
//! - [`mod@plan`]: the pure planning function (IK with the goal's track policy, timing within the
//!   velocity limits, the paper's cubic, the cubic from a moving state, quintic, via points).
//! - [`timing`]: torque-limited time scaling (inverse dynamics of the chain along the path).
//! - [`sample`]: the sampled peak speed and excursion of a trajectory (what both check).
//! - [`service`]: the message-driven planner state ([`Planner`]) and [`run`], its bus wiring.
//! - [`history`]: the plan history on disk (`history_dir`).
//!
//! The planner holds the model's chain ([`wmra_model::chain::Chain`]): the arm on the
//! straight track (4 DOF, `[theta1, theta2, theta3, y_b]`), on a track of lines and arcs round
//! the chair (4 DOF, `s` the arc length) or with the vertical rail too (5 DOF, `z_b`). Joint
//! vectors are `Vector5` (slot 4 is 0 at 4 DOF); the wire carries `chain.dof()` entries.
//!
//! The wire form of trajectories and the validity of messages are `wmra_wire::codec` and
//! `wmra_proto::valid`. This file holds the service's parameters ([`Params`], a TOML file),
//! its configuration ([`Config`]) and command-line arguments ([`Args`]).

use serde::{Deserialize, Serialize};
use wmra_bus::{ParamsError, ServiceArgs, ServiceConfig, ServiceParams};
use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::trajectory::SLOTS;

pub mod history;
pub mod plan;
pub mod sample;
pub mod service;
pub mod timing;

pub use plan::{plan, Plan, Rejection, Start};
pub use service::{run, Planner};
pub use wmra_proto::valid::{effective_planner, DEFAULT_PLANNER};

/// Planner parameters (a TOML file; every key optional).
///
/// ```toml
/// duration_safety = 1.25   # automatic duration = 1.25 x the shortest within velocity limits
/// min_duration = 0.25      # s, shortest automatically timed segment
/// timing = "velocity"      # or "torque": the shortest duration within the effort bounds
/// effort_fraction = 0.9    # torque timing: the bounds are this fraction of the effort limits
/// joint_margin = 0.0087    # rad (0.5 deg): keep the joint targets this far from the limits
/// track_margin = 0.002     # m: the same for the track (and the rail)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// When a goal gives no duration, each segment takes this factor (>= 1) times the shortest
    /// duration that keeps every joint within its velocity limit, so the peak speed is at most
    /// `limit / duration_safety`. Default 1.25 (peaks at 80 % of the limit).
    pub duration_safety: f64,
    /// Shortest automatically timed segment, s (> 0): a goal at the current position, or a
    /// tiny move, still takes this long. Default 0.25 s.
    pub min_duration: f64,
    /// How a goal without a duration is timed. Default `velocity`.
    pub timing: Timing,
    /// Torque timing: the effort bounds are this fraction of `effort_limits` (room for the
    /// feedback part of the controller). (0, 1], default 0.9.
    pub effort_fraction: f64,
    /// Torque timing: effort limits [N·m, N·m, N·m, N] (and N for the rail), one per
    /// coordinate of the model (4, or 5 with the rail; finite, > 0); default: the model's.
    pub effort_limits: Option<Vec<f64>>,
    /// Keep every joint target at least this far inside its position limits when the goal
    /// allows it (else the limits themselves, with a `limit_margin` warning), rad. [0, 0.5],
    /// default 0.5° = 0.008727 rad.
    pub joint_margin: f64,
    /// The same for the track position (and the rail's `z_b`, 5 DOF), m. [0, 0.1], default
    /// 0.002 m.
    pub track_margin: f64,
    /// Keep the plan history in this folder (`<run>.<name>.plans`), so that a restarted
    /// planner serves it again and answers a repeated Admission identically. Default: in
    /// memory only.
    pub history_dir: Option<std::path::PathBuf>,
}

/// How a goal without a duration is timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Timing {
    /// `duration_safety` × the shortest duration within the velocity limits.
    Velocity,
    /// The shortest duration within the velocity limits and the effort bounds
    /// (`effort_fraction` × `effort_limits`) of the inverse dynamics along the path.
    Torque,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            duration_safety: 1.25,
            min_duration: 0.25,
            timing: Timing::Velocity,
            effort_fraction: 0.9,
            effort_limits: None,
            joint_margin: 0.5_f64.to_radians(),
            track_margin: 0.002,
            history_dir: None,
        }
    }
}

impl Params {
    /// The effort bounds of torque timing, in `q` order: the first `model.dof()` entries are
    /// meaningful (slot 4 is 0 at 4 DOF).
    pub fn effort_bounds(&self, model: &Chain) -> [f64; SLOTS] {
        let lim = match &self.effort_limits {
            Some(e) => {
                let mut lim = [0.0; SLOTS];
                for (l, v) in lim.iter_mut().zip(e.iter().take(model.dof())) {
                    *l = *v;
                }
                lim
            }
            None => model.effort_limits(),
        };
        timing::scaled(&lim, self.effort_fraction)
    }

    /// The position margin of each coordinate, in `q` order (the rail's is `track_margin`).
    pub fn margins(&self) -> [f64; SLOTS] {
        let mut m = [self.joint_margin; SLOTS];
        m[S] = self.track_margin;
        m[Z_B] = self.track_margin;
        m
    }
}

impl ServiceParams for Params {
    const SERVICE: &'static str = "planner";

    fn validate(&self, model: &Chain) -> Result<(), ParamsError> {
        if !(self.duration_safety.is_finite() && self.duration_safety >= 1.0) {
            return Err(Self::invalid(
                "duration_safety",
                self.duration_safety,
                "finite and >= 1",
            ));
        }
        Self::in_range("min_duration", self.min_duration, 0.0, 3600.0)?;
        Self::in_range("effort_fraction", self.effort_fraction, 0.0, 1.0)?;
        if let Some(e) = &self.effort_limits {
            let dof = model.dof();
            if e.len() != dof {
                return Err(Self::invalid(
                    "effort_limits",
                    format!("{e:?}"),
                    format!(
                        "{dof} entries: the model has {dof} DOF [{}]",
                        model.joint_names().join(", ")
                    ),
                ));
            }
            for (i, v) in e.iter().enumerate() {
                if !(v.is_finite() && *v > 0.0) {
                    return Err(Self::invalid(
                        format!("effort_limits[{i}]"),
                        v,
                        "finite and > 0",
                    ));
                }
            }
        }
        if !(self.joint_margin.is_finite() && (0.0..=0.5).contains(&self.joint_margin)) {
            return Err(Self::invalid(
                "joint_margin",
                self.joint_margin,
                "in [0, 0.5] rad",
            ));
        }
        if !(self.track_margin.is_finite() && (0.0..=0.1).contains(&self.track_margin)) {
            return Err(Self::invalid(
                "track_margin",
                self.track_margin,
                "in [0, 0.1] m",
            ));
        }
        Ok(())
    }
}

/// Everything [`run`] needs besides the session: `instance` is this planner's name (it answers
/// the goals whose `planner` is this name; empty goal field: [`DEFAULT_PLANNER`]); its
/// liveliness token is `alive/planner/<name>`.
pub type Config = ServiceConfig<Params>;

/// Command-line arguments of the planner.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags, model, parameter file, planner name (`--instance`, default `default`).
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Override `duration_safety` (>= 1).
    #[arg(long, value_name = "FACTOR")]
    pub duration_safety: Option<f64>,
    /// Override `min_duration`, s.
    #[arg(long, value_name = "SECONDS")]
    pub min_duration: Option<f64>,
    /// Override `timing`.
    #[arg(long, value_enum)]
    pub timing: Option<Timing>,
    /// Override `history_dir` (keep the plan history on disk).
    #[arg(long, value_name = "DIR")]
    pub history_dir: Option<std::path::PathBuf>,
}

impl Args {
    /// Read the files, apply the overrides, validate.
    pub fn into_config(self) -> anyhow::Result<Config> {
        self.service.load(DEFAULT_PLANNER, |p: &mut Params| {
            if let Some(v) = self.duration_safety {
                p.duration_safety = v;
            }
            if let Some(v) = self.min_duration {
                p.min_duration = v;
            }
            if let Some(t) = self.timing {
                p.timing = t;
            }
            if let Some(d) = &self.history_dir {
                p.history_dir = Some(d.clone());
            }
        })
    }
}

/// Open a session from the flags and run until Ctrl-C / SIGTERM.
pub async fn main(args: Args) -> anyhow::Result<()> {
    let zenoh = args.service.zenoh.clone();
    let cfg = args.into_config()?;
    wmra_bus::serve(&zenoh, |s| async move {
        run(&s, cfg, wmra_bus::shutdown_signal()).await
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_defaults_validate_and_parse() {
        let m = Chain::default();
        Params::default().validate(&m).expect("defaults");
        let p = Params::from_toml_str("duration_safety = 2.0\n", &m).expect("parses");
        assert_eq!(p.duration_safety, 2.0);
        assert_eq!(p.min_duration, Params::default().min_duration);
        let e = Params::from_toml_str("duration_safety = 0.5\n", &m).expect_err("bound");
        assert!(e.to_string().contains("duration_safety"), "{e}");
        assert!(e.to_string().contains(">= 1"), "{e}");
        let e = Params::from_toml_str("min_duration = -1.0\n", &m).expect_err("bound");
        assert!(e.to_string().contains("min_duration"), "{e}");
        let e = Params::from_toml_str("speed = 1.0\n", &m).expect_err("unknown");
        assert!(e.to_string().contains("speed"), "{e}");
    }

    #[test]
    fn args_become_config() {
        let args = Args {
            service: ServiceArgs {
                zenoh: wmra_bus::ZenohArgs::loopback("r1", vec![], vec![]),
                instance: Some("left".into()),
                ..Default::default()
            },
            duration_safety: Some(1.5),
            min_duration: None,
            timing: None,
            history_dir: None,
        };
        let cfg = args.clone().into_config().expect("valid");
        assert_eq!(cfg.instance, "left");
        assert_eq!(cfg.params.duration_safety, 1.5);
        assert_eq!(cfg.topics.run(), "r1");
        let mut bad = args.clone();
        bad.service.instance = Some("a/b".into());
        assert!(bad.into_config().is_err());
        let mut dflt = args;
        dflt.service.instance = None;
        assert_eq!(dflt.into_config().expect("valid").instance, "default");
    }
}
