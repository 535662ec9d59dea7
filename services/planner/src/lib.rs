//! `wmra-planner`: the planner service. It answers each `Admission` addressed to its name (a
//! goal admitted by the plant, with the state it takes effect at) with a joint trajectory
//! starting at the admission step, published as a `PlanResult` on `plan` (or a rejection
//! naming the joint and bound), and keeps every result of the run in the queryable
//! `plan/history/<name>` for a restarted dynamics service and a late bridge.
//!
//! Modules:
//! - [`mod@plan`]: the pure planning function (IK with the goal's track policy, timing within the
//!   velocity limits, the paper's cubic, the cubic from a moving state, quintic, via points).
//! - [`service`]: the message-driven planner state ([`Planner`]) and [`run`], its bus wiring.
//!
//! The wire form of trajectories and the validity of messages are `wmra_proto::codec` and
//! `wmra_proto::valid`. This file holds the service's parameters ([`Params`], a TOML file),
//! its configuration ([`Config`]) and command-line arguments ([`Args`]).

use serde::{Deserialize, Serialize};
use wmra_bus::{ParamsError, ServiceArgs, ServiceConfig, ServiceParams};
use wmra_model::Model;

pub mod plan;
pub mod service;

pub use plan::{plan, Plan, Rejection, Start};
pub use service::{run, Planner};
pub use wmra_proto::valid::{effective_planner, DEFAULT_PLANNER};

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

impl ServiceParams for Params {
    const SERVICE: &'static str = "planner";

    fn validate(&self, _model: &Model) -> Result<(), ParamsError> {
        if !(self.duration_safety.is_finite() && self.duration_safety >= 1.0) {
            return Err(Self::invalid(
                "duration_safety",
                self.duration_safety,
                "finite and >= 1",
            ));
        }
        Self::in_range("min_duration", self.min_duration, 0.0, 3600.0)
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
