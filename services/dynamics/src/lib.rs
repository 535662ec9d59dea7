//! `wmra-dynamics`: the dynamics (controller) service. It answers every `JointState k` of the
//! plant with `TorqueCommand k`: computed-torque control along the active planned trajectory
//! (feed-forward = inverse dynamics along the reference, eq. 31, plus PD feedback through the
//! mass matrix). Lockstep: a state that admits goals is answered only once their plan results
//! are known; the active trajectory is a pure function of the plan results and `k`, and at
//! start the service reloads `plan/history/*`, so a restarted instance answers exactly as the
//! one it replaces.
//!
//! Modules:
//! - [`control`]: the control law, a pure function of the model, gains, state and reference.
//! - [`active`]: the active-trajectory rule over the known plan results.
//! - [`service`]: the message-driven controller state ([`Controller`]) and [`run`], its bus
//!   wiring.
//!
//! This file holds the service's parameters ([`Params`], a TOML file), its configuration
//! ([`Config`]) and command-line arguments ([`Args`]).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use wmra_model::{Model, Vector4, NDOF};
use wmra_proto::topics::Topics;

pub mod active;
pub mod control;
pub mod service;

pub use active::{active_plan, KnownPlan};
pub use control::{computed_torque, Gains, Reference, Torque};
pub use service::{run, Controller};

/// The instance name used when none is given.
pub const DEFAULT_INSTANCE: &str = "main";

/// Dynamics parameters (a TOML file; every key optional).
///
/// ```toml
/// kp = [900.0, 900.0, 900.0, 900.0]   # s^-2
/// kd = [60.0, 60.0, 60.0, 60.0]       # s^-1
/// plan_wait_warn = 2.0                # s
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
    /// Wall-clock seconds to wait for a plan result before a `plan_wait` warning (the wait
    /// itself goes on: that is lockstep). Default 2 s.
    pub plan_wait_warn: f64,
    /// Wall-clock seconds to collect `plan/history/*` replies at start. Default 2 s.
    pub history_timeout: f64,
}

impl Default for Params {
    fn default() -> Self {
        let g = Gains::critically_damped(30.0);
        Self {
            kp: g.kp.into(),
            kd: g.kd.into(),
            plan_wait_warn: 2.0,
            history_timeout: 2.0,
        }
    }
}

/// A parameter file or value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A value is outside its bound.
    #[error("{field} = {value} is invalid: must be {bound}")]
    Invalid {
        /// The parameter, e.g. `kp[2]`.
        field: String,
        /// Its value.
        value: f64,
        /// The bound, in words.
        bound: &'static str,
    },
    /// The TOML did not parse into parameters.
    #[error("dynamics params: {0}")]
    Parse(String),
    /// The file could not be read.
    #[error("dynamics params {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        message: String,
    },
}

impl Params {
    /// Check every bound.
    pub fn validate(&self) -> Result<(), ParamsError> {
        for (name, gains) in [("kp", &self.kp), ("kd", &self.kd)] {
            for (i, g) in gains.iter().enumerate() {
                if !(g.is_finite() && *g >= 0.0) {
                    return Err(ParamsError::Invalid {
                        field: format!("{name}[{i}]"),
                        value: *g,
                        bound: "finite and >= 0",
                    });
                }
            }
        }
        for (name, v) in [
            ("plan_wait_warn", self.plan_wait_warn),
            ("history_timeout", self.history_timeout),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                return Err(ParamsError::Invalid {
                    field: name.to_string(),
                    value: v,
                    bound: "in (0, 3600] s",
                });
            }
        }
        Ok(())
    }

    /// The gains as vectors.
    pub fn gains(&self) -> Gains {
        Gains {
            kp: Vector4::from(self.kp),
            kd: Vector4::from(self.kd),
        }
    }

    /// Parse and validate TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ParamsError> {
        let p: Self = toml::from_str(text).map_err(|e| ParamsError::Parse(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// Read, parse and validate a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|e| ParamsError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }
}

/// Everything [`run`] needs besides the session.
#[derive(Debug, Clone)]
pub struct Config {
    /// The run's key expressions.
    pub topics: Topics,
    /// Instance name (liveliness token `alive/dynamics/<instance>`).
    pub instance: String,
    /// The arm.
    pub model: Model,
    /// Control parameters.
    pub params: Params,
}

/// Command-line arguments of the dynamics service.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags and the run id.
    #[command(flatten)]
    pub zenoh: wmra_bus::ZenohArgs,
    /// Model file (TOML); default: the built-in uArm-like model.
    #[arg(long, value_name = "FILE.toml")]
    pub model: Option<PathBuf>,
    /// Dynamics parameter file (TOML); the flags below override it.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Instance name.
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
    /// Critically damped gains of this natural frequency on every coordinate, rad/s
    /// (`kp = w²`, `kd = 2 w`), overriding the file's.
    #[arg(long, value_name = "RAD_PER_S")]
    pub natural_frequency: Option<f64>,
    /// Override `plan_wait_warn`, s.
    #[arg(long, value_name = "SECONDS")]
    pub plan_wait_warn: Option<f64>,
    /// Override `history_timeout`, s.
    #[arg(long, value_name = "SECONDS")]
    pub history_timeout: Option<f64>,
}

impl Args {
    /// Read the files, apply the overrides, validate.
    pub fn into_config(self) -> anyhow::Result<Config> {
        let topics = self.zenoh.topics()?;
        let model = Model::from_optional_file(self.model.as_deref()).context("--model")?;
        let mut params = match &self.params {
            Some(p) => Params::from_file(p).with_context(|| format!("--params {}", p.display()))?,
            None => Params::default(),
        };
        if let Some(w) = self.natural_frequency {
            if !(w.is_finite() && w >= 0.0) {
                anyhow::bail!("--natural-frequency = {w} is invalid: must be finite and >= 0");
            }
            let g = Gains::critically_damped(w);
            params.kp = g.kp.into();
            params.kd = g.kd.into();
        }
        if let Some(v) = self.plan_wait_warn {
            params.plan_wait_warn = v;
        }
        if let Some(v) = self.history_timeout {
            params.history_timeout = v;
        }
        params.validate().context("dynamics parameters")?;
        let instance = self
            .instance
            .unwrap_or_else(|| DEFAULT_INSTANCE.to_string());
        wmra_proto::topics::validate_name(&instance).context("--instance")?;
        Ok(Config {
            topics,
            instance,
            model,
            params,
        })
    }
}

/// Open a session from the flags and run until Ctrl-C / SIGTERM.
pub async fn main(args: Args) -> anyhow::Result<()> {
    let zenoh = args.zenoh.clone();
    let cfg = args.into_config()?;
    let session = zenoh.open().await.context("opening the Zenoh session")?;
    let result = run(&session, cfg, wmra_bus::shutdown_signal()).await;
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_defaults_validate_and_parse() {
        let d = Params::default();
        d.validate().expect("defaults");
        assert_eq!(d.kp, [900.0; 4]);
        assert_eq!(d.kd, [60.0; 4]);
        let p = Params::from_toml_str("kp = [100.0, 200.0, 300.0, 400.0]\n").expect("parses");
        assert_eq!(p.kp[3], 400.0);
        assert_eq!(p.kd, d.kd);
        let e = Params::from_toml_str("kd = [1.0, -1.0, 0.0, 0.0]\n").expect_err("bound");
        assert!(e.to_string().contains("kd[1]"), "{e}");
        assert!(e.to_string().contains(">= 0"), "{e}");
        let e = Params::from_toml_str("plan_wait_warn = 0.0\n").expect_err("bound");
        assert!(e.to_string().contains("plan_wait_warn"), "{e}");
        let e = Params::from_toml_str("ki = 1.0\n").expect_err("unknown");
        assert!(e.to_string().contains("ki"), "{e}");
    }

    #[test]
    fn args_become_config() {
        let args = Args {
            zenoh: wmra_bus::ZenohArgs::loopback("r2", vec![], vec![]),
            model: None,
            params: None,
            instance: None,
            natural_frequency: Some(10.0),
            plan_wait_warn: Some(0.5),
            history_timeout: None,
        };
        let cfg = args.clone().into_config().expect("valid");
        assert_eq!(cfg.instance, "main");
        assert_eq!(cfg.params.kp, [100.0; 4]);
        assert_eq!(cfg.params.kd, [20.0; 4]);
        assert_eq!(cfg.params.plan_wait_warn, 0.5);
        let mut bad = args;
        bad.natural_frequency = Some(f64::NAN);
        assert!(bad.into_config().is_err());
    }
}
