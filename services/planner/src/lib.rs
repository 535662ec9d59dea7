//! `wmra-planner`: the planner service. It turns an admitted goal (a tool position, optional
//! via points) into a joint trajectory starting at the admission step, and publishes it as a
//! `PlanResult` on `plan` (or a rejection naming the joint and bound), keeping every result of
//! the run in the queryable `plan/history/<name>` for a restarted dynamics service.
//!
//! Modules:
//! - [`mod@plan`]: the pure planning function (IK with the goal's track policy, timing within the
//!   velocity limits, the paper's cubic, the cubic from a moving state, quintic, via points).
//! - [`convert`]: the one conversion between model trajectories and `v1::Trajectory`, shared
//!   with the dynamics service.
//! - [`service`]: the message-driven planner state ([`Planner`]) and [`run`], its bus wiring.
//!
//! This file holds the service's parameters ([`Params`], a TOML file), its configuration
//! ([`Config`]) and command-line arguments ([`Args`]).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use wmra_model::Model;
use wmra_proto::topics::Topics;

pub mod convert;
pub mod plan;
pub mod service;

pub use convert::{trajectory_from_proto, trajectory_to_proto};
pub use plan::{plan, Plan, Rejection, Start};
pub use service::{run, Planner};

/// The planner name used when a goal names none.
pub const DEFAULT_PLANNER: &str = "default";

/// The planner a goal's `planner` field designates (empty: [`DEFAULT_PLANNER`]).
pub fn effective_planner(name: &str) -> &str {
    if name.is_empty() {
        DEFAULT_PLANNER
    } else {
        name
    }
}

/// Planner parameters (a TOML file; every key optional).
///
/// ```toml
/// duration_safety = 1.25   # automatic duration = 1.25 x the shortest within velocity limits
/// min_duration = 0.25      # s, shortest automatically timed segment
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
}

impl Default for Params {
    fn default() -> Self {
        Self {
            duration_safety: 1.25,
            min_duration: 0.25,
        }
    }
}

/// A parameter file or value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A value is outside its bound.
    #[error("{field} = {value} is invalid: must be {bound}")]
    Invalid {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The bound, in words.
        bound: &'static str,
    },
    /// The TOML did not parse into parameters.
    #[error("planner params: {0}")]
    Parse(String),
    /// The file could not be read.
    #[error("planner params {path}: {message}")]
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
        let bad = |field, value, bound| {
            Err(ParamsError::Invalid {
                field,
                value,
                bound,
            })
        };
        if !(self.duration_safety.is_finite() && self.duration_safety >= 1.0) {
            return bad("duration_safety", self.duration_safety, "finite and >= 1");
        }
        if !(self.min_duration.is_finite()
            && self.min_duration > 0.0
            && self.min_duration <= 3600.0)
        {
            return bad("min_duration", self.min_duration, "in (0, 3600] s");
        }
        Ok(())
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
    /// This planner's name: it handles the goals whose `planner` is this name (empty goal
    /// field: [`DEFAULT_PLANNER`]); its liveliness token is `alive/planner/<name>`.
    pub instance: String,
    /// The arm.
    pub model: Model,
    /// Planning parameters.
    pub params: Params,
}

/// Command-line arguments of the planner.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Zenoh flags and the run id.
    #[command(flatten)]
    pub zenoh: wmra_bus::ZenohArgs,
    /// Model file (TOML); default: the built-in uArm-like model.
    #[arg(long, value_name = "FILE.toml")]
    pub model: Option<PathBuf>,
    /// Planner parameter file (TOML); the flags below override it.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Planner name (goals address it by this name).
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
    /// Override `duration_safety` (>= 1).
    #[arg(long, value_name = "FACTOR")]
    pub duration_safety: Option<f64>,
    /// Override `min_duration`, s.
    #[arg(long, value_name = "SECONDS")]
    pub min_duration: Option<f64>,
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
        if let Some(v) = self.duration_safety {
            params.duration_safety = v;
        }
        if let Some(v) = self.min_duration {
            params.min_duration = v;
        }
        params.validate().context("planner parameters")?;
        let instance = self.instance.unwrap_or_else(|| DEFAULT_PLANNER.to_string());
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
        Params::default().validate().expect("defaults");
        let p = Params::from_toml_str("duration_safety = 2.0\n").expect("parses");
        assert_eq!(p.duration_safety, 2.0);
        assert_eq!(p.min_duration, Params::default().min_duration);
        let e = Params::from_toml_str("duration_safety = 0.5\n").expect_err("bound");
        assert!(e.to_string().contains("duration_safety"), "{e}");
        assert!(e.to_string().contains(">= 1"), "{e}");
        let e = Params::from_toml_str("min_duration = -1.0\n").expect_err("bound");
        assert!(e.to_string().contains("min_duration"), "{e}");
        let e = Params::from_toml_str("speed = 1.0\n").expect_err("unknown");
        assert!(e.to_string().contains("speed"), "{e}");
    }

    #[test]
    fn args_become_config() {
        let args = Args {
            zenoh: wmra_bus::ZenohArgs::loopback("r1", vec![], vec![]),
            model: None,
            params: None,
            instance: Some("left".into()),
            duration_safety: Some(1.5),
            min_duration: None,
        };
        let cfg = args.clone().into_config().expect("valid");
        assert_eq!(cfg.instance, "left");
        assert_eq!(cfg.params.duration_safety, 1.5);
        assert_eq!(cfg.topics.run(), "r1");
        let mut bad = args;
        bad.instance = Some("a/b".into());
        assert!(bad.into_config().is_err());
    }

    #[test]
    fn empty_planner_field_means_default() {
        assert_eq!(effective_planner(""), "default");
        assert_eq!(effective_planner("x"), "x");
    }
}
