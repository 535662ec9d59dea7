//! `wmra-dynamics`: the dynamics (controller) service. It answers every `JointState k` of the
//! plant with `TorqueCommand k`: computed-torque control along the active planned trajectory
//! (feed-forward = inverse dynamics along the reference, eq. 31, plus PD feedback through the
//! mass matrix). Lockstep: a state that admits goals is answered only once their plan results
//! are known (or refused, or overdue: the goal then ends rejected and the plant hears it from
//! the torque stream); the active trajectory is a pure function of the plan results and `k`,
//! and at the first state of each run epoch the service loads `plan/history/*`, so a restarted
//! instance answers exactly as the one it replaces and a new run starts afresh.
//!
//! Modules:
//! - [`control`]: the control law, a pure function of the model, gains, state and reference.
//! - [`active`]: the active-trajectory and latest-goal rules over the known plan results.
//! - [`controller`]: the message-driven controller state ([`Controller`]), no I/O.
//! - [`service`]: [`run`], its bus wiring.
//!
//! This file holds the service's parameters ([`Params`], a TOML file), its configuration
//! ([`Config`]) and command-line arguments ([`Args`]).

use serde::{Deserialize, Serialize};
use wmra_bus::{ParamsError, ServiceArgs, ServiceConfig, ServiceParams};
use wmra_model::{Model, Vector4, NDOF};

pub mod active;
pub mod control;
pub mod controller;
pub mod service;

pub use active::{active_plan, latest_goal, KnownPlan};
pub use control::{computed_torque, Gains, Reference, Torque};
pub use controller::Controller;
pub use service::run;

/// The instance name used when none is given.
pub const DEFAULT_INSTANCE: &str = "main";

/// Dynamics parameters (a TOML file; every key optional).
///
/// ```toml
/// kp = [900.0, 900.0, 900.0, 900.0]   # s^-2
/// kd = [60.0, 60.0, 60.0, 60.0]       # s^-1
/// plan_timeout = 5.0                  # s
/// history_timeout = 2.0               # s
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Position gain per coordinate `[theta1, theta2, theta3, y_b]`, s⁻² (finite, >= 0).
    /// Default 900 (natural frequency 30 rad/s).
    pub kp: [f64; NDOF],
    /// Velocity gain per coordinate, s⁻¹ (finite, >= 0). Default 60 (critically damped).
    pub kd: [f64; NDOF],
    /// Wall-clock seconds a state admitting a goal waits for that goal's PlanResult (the plant
    /// is held meanwhile: lockstep). After it the goal ends rejected (`plan_timeout`), the
    /// plant hears so from the torque stream, and the run goes on holding. (0, 3600], default
    /// 5 s.
    pub plan_timeout: f64,
    /// Wall-clock seconds to collect `plan/history/*` replies at the first state of a run
    /// epoch. (0, 3600], default 2 s.
    pub history_timeout: f64,
}

impl Default for Params {
    fn default() -> Self {
        let g = Gains::critically_damped(30.0);
        Self {
            kp: g.kp.into(),
            kd: g.kd.into(),
            plan_timeout: 5.0,
            history_timeout: 2.0,
        }
    }
}

impl ServiceParams for Params {
    const SERVICE: &'static str = "dynamics";

    fn validate(&self, _model: &Model) -> Result<(), ParamsError> {
        for (name, gains) in [("kp", &self.kp), ("kd", &self.kd)] {
            for (i, g) in gains.iter().enumerate() {
                if !(g.is_finite() && *g >= 0.0) {
                    return Err(Self::invalid(format!("{name}[{i}]"), g, "finite and >= 0"));
                }
            }
        }
        Self::in_range("plan_timeout", self.plan_timeout, 0.0, 3600.0)?;
        Self::in_range("history_timeout", self.history_timeout, 0.0, 3600.0)
    }
}

impl Params {
    /// The gains as vectors.
    pub fn gains(&self) -> Gains {
        Gains {
            kp: Vector4::from(self.kp),
            kd: Vector4::from(self.kd),
        }
    }
}

/// Everything [`run`] needs besides the session (instance: liveliness token
/// `alive/dynamics/<instance>`).
pub type Config = ServiceConfig<Params>;

/// Command-line arguments of the dynamics service.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags, model, parameter file, instance name.
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Critically damped gains of this natural frequency on every coordinate, rad/s
    /// (`kp = w²`, `kd = 2 w`), overriding the file's.
    #[arg(long, value_name = "RAD_PER_S")]
    pub natural_frequency: Option<f64>,
    /// Override `plan_timeout`, s.
    #[arg(long, value_name = "SECONDS")]
    pub plan_timeout: Option<f64>,
    /// Override `history_timeout`, s.
    #[arg(long, value_name = "SECONDS")]
    pub history_timeout: Option<f64>,
}

impl Args {
    /// Read the files, apply the overrides, validate.
    pub fn into_config(self) -> anyhow::Result<Config> {
        if let Some(w) = self.natural_frequency {
            if !(w.is_finite() && w >= 0.0) {
                anyhow::bail!("--natural-frequency = {w} is invalid: must be finite and >= 0");
            }
        }
        self.service.load(DEFAULT_INSTANCE, |p: &mut Params| {
            if let Some(w) = self.natural_frequency {
                let g = Gains::critically_damped(w);
                p.kp = g.kp.into();
                p.kd = g.kd.into();
            }
            if let Some(v) = self.plan_timeout {
                p.plan_timeout = v;
            }
            if let Some(v) = self.history_timeout {
                p.history_timeout = v;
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
        let m = Model::default();
        let d = Params::default();
        d.validate(&m).expect("defaults");
        assert_eq!(d.kp, [900.0; 4]);
        assert_eq!(d.kd, [60.0; 4]);
        let p = Params::from_toml_str("kp = [100.0, 200.0, 300.0, 400.0]\n", &m).expect("parses");
        assert_eq!(p.kp[3], 400.0);
        assert_eq!(p.kd, d.kd);
        let e = Params::from_toml_str("kd = [1.0, -1.0, 0.0, 0.0]\n", &m).expect_err("bound");
        assert!(e.to_string().contains("kd[1]"), "{e}");
        assert!(e.to_string().contains(">= 0"), "{e}");
        let e = Params::from_toml_str("plan_timeout = 0.0\n", &m).expect_err("bound");
        assert!(e.to_string().contains("plan_timeout"), "{e}");
        let e = Params::from_toml_str("ki = 1.0\n", &m).expect_err("unknown");
        assert!(e.to_string().contains("ki"), "{e}");
    }

    #[test]
    fn args_become_config() {
        let args = Args {
            service: ServiceArgs {
                zenoh: wmra_bus::ZenohArgs::loopback("r2", vec![], vec![]),
                ..Default::default()
            },
            natural_frequency: Some(10.0),
            plan_timeout: Some(0.5),
            history_timeout: None,
        };
        let cfg = args.clone().into_config().expect("valid");
        assert_eq!(cfg.instance, "main");
        assert_eq!(cfg.params.kp, [100.0; 4]);
        assert_eq!(cfg.params.kd, [20.0; 4]);
        assert_eq!(cfg.params.plan_timeout, 0.5);
        let mut bad = args;
        bad.natural_frequency = Some(f64::NAN);
        assert!(bad.into_config().is_err());
    }
}
