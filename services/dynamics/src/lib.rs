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
//!
//! The model is the chain (`wmra_model::chain::Chain`): 4 DOF `[theta1, theta2, theta3, y_b]`
//! (`s` on a curved track) or 5 with the rail `z_b`; joint vectors are `Vector5`, slot 4 used
//! only at 5 DOF, and the wire carries the model's `dof` entries.

use serde::{Deserialize, Serialize};
use wmra_bus::{ParamsError, ServiceArgs, ServiceConfig, ServiceParams};
use wmra_model::chain::Chain;
use wmra_model::Vector5;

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

/// Natural frequency of the default gains, rad/s (`kp = 900 s⁻²`, `kd = 60 s⁻¹`).
pub const DEFAULT_NATURAL_FREQUENCY: f64 = 30.0;

/// Dynamics parameters (a TOML file; every key optional).
///
/// ```toml
/// kp = [900.0, 900.0, 900.0, 900.0]   # s^-2, one per coordinate (5 with the rail)
/// kd = [60.0, 60.0, 60.0, 60.0]       # s^-1
/// plan_timeout = 5.0                  # s
/// history_timeout = 2.0               # s
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Position gain per coordinate in `q` order, exactly the model's DOF count of entries
    /// (`[theta1, theta2, theta3, y_b]`, or `s` for `y_b` on a curved track, plus `z_b` with
    /// the rail), s⁻² (finite, >= 0). `None` (the key absent): 900 on every coordinate
    /// (natural frequency [`DEFAULT_NATURAL_FREQUENCY`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kp: Option<Vec<f64>>,
    /// Velocity gain per coordinate, s⁻¹ (finite, >= 0), as many as `kp`. `None`: 60 on
    /// every coordinate (critically damped).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kd: Option<Vec<f64>>,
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
        Self {
            kp: None,
            kd: None,
            plan_timeout: 5.0,
            history_timeout: 2.0,
        }
    }
}

impl ServiceParams for Params {
    const SERVICE: &'static str = "dynamics";

    fn validate(&self, model: &Chain) -> Result<(), ParamsError> {
        let dof = model.dof();
        for (name, gains) in [("kp", &self.kp), ("kd", &self.kd)] {
            let Some(gains) = gains else { continue };
            if gains.len() != dof {
                return Err(Self::invalid(
                    name,
                    format!("{gains:?}"),
                    format!(
                        "{dof} entries, one per coordinate: the model has {dof} DOF [{}]",
                        model.joint_names().join(", ")
                    ),
                ));
            }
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
    /// The gains as vectors: a key absent is [`DEFAULT_NATURAL_FREQUENCY`]'s critically
    /// damped gain on all five slots; a list given fills its slots (the model's `dof`, once
    /// validated) and leaves the rest 0.
    pub fn gains(&self) -> Gains {
        let d = Gains::critically_damped(DEFAULT_NATURAL_FREQUENCY);
        let slots = |v: &Option<Vec<f64>>, d: Vector5<f64>| match v {
            None => d,
            Some(v) => Vector5::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0)),
        };
        Gains {
            kp: slots(&self.kp, d.kp),
            kd: slots(&self.kd, d.kd),
        }
    }

    /// Set `kp` and `kd` to the first `dof` slots of `g` (e.g.
    /// `Gains::critically_damped(w)` for a natural frequency `w`).
    pub fn set_gains(&mut self, g: &Gains, dof: usize) {
        self.kp = Some(g.kp.iter().take(dof).copied().collect());
        self.kd = Some(g.kd.iter().take(dof).copied().collect());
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
        let mut cfg = self.service.load(DEFAULT_INSTANCE, |p: &mut Params| {
            if self.natural_frequency.is_some() {
                // Replaced below, once the model's DOF count is known.
                p.kp = None;
                p.kd = None;
            }
            if let Some(v) = self.plan_timeout {
                p.plan_timeout = v;
            }
            if let Some(v) = self.history_timeout {
                p.history_timeout = v;
            }
        })?;
        if let Some(w) = self.natural_frequency {
            let dof = cfg.model.dof();
            cfg.params.set_gains(&Gains::critically_damped(w), dof);
            cfg.params.validate(&cfg.model)?;
        }
        Ok(cfg)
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
        let d = Params::default();
        d.validate(&m).expect("defaults");
        assert_eq!(d.gains().kp, Vector5::repeat(900.0));
        assert_eq!(d.gains().kd, Vector5::repeat(60.0));
        let p = Params::from_toml_str("kp = [100.0, 200.0, 300.0, 400.0]\n", &m).expect("parses");
        assert_eq!(p.gains().kp[3], 400.0);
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
    fn gains_have_the_model_s_dof_count() {
        let rail = Chain::from_file(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../examples/models/around-chair-rail.toml"),
        )
        .expect("the example model");
        assert_eq!(rail.dof(), 5);
        // Defaults: every coordinate, the rail's included.
        let d = Params::default();
        d.validate(&rail).expect("defaults at 5 DOF");
        assert_eq!(d.gains(), Gains::critically_damped(30.0));
        // Four gains on a 5-DOF model: refused, naming the key and the DOF.
        let e = Params::from_toml_str("kp = [100.0, 200.0, 300.0, 400.0]\n", &rail)
            .expect_err("4 entries at 5 DOF");
        assert_eq!(e.field(), Some("kp"));
        let text = e.to_string();
        assert!(
            text.contains("the model has 5 DOF [theta1, theta2, theta3, s, z_b]"),
            "{text}"
        );
        assert_eq!(
            text,
            "dynamics params: kp = [100.0, 200.0, 300.0, 400.0] is invalid: must be 5 entries, \
             one per coordinate: the model has 5 DOF [theta1, theta2, theta3, s, z_b]"
        );
        let p = Params::from_toml_str("kd = [1.0, 2.0, 3.0, 4.0, 5.0]\n", &rail).expect("5");
        assert_eq!(p.gains().kd, Vector5::new(1.0, 2.0, 3.0, 4.0, 5.0));
        assert_eq!(p.gains().kp, Vector5::repeat(900.0));
        // Five on the straight-track 4-DOF model: refused too.
        let e = Params::from_toml_str("kd = [1.0, 2.0, 3.0, 4.0, 5.0]\n", &Chain::default())
            .expect_err("5 entries at 4 DOF");
        assert_eq!(e.field(), Some("kd"));
        assert!(
            e.to_string()
                .contains("the model has 4 DOF [theta1, theta2, theta3, y_b]"),
            "{e}"
        );
        // A bad entry at 5 DOF names its index as at 4.
        let e = Params::from_toml_str("kp = [1.0, 1.0, 1.0, 1.0, -1.0]\n", &rail).expect_err("<0");
        assert_eq!(e.field(), Some("kp[4]"));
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
        assert_eq!(cfg.params.kp, Some(vec![100.0; 4]));
        assert_eq!(cfg.params.kd, Some(vec![20.0; 4]));
        assert_eq!(cfg.params.plan_timeout, 0.5);
        // With the rail, the natural frequency sets all five.
        let mut rail = args.clone();
        rail.service.model = Some(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../examples/models/around-chair-rail.toml"),
        );
        let cfg = rail.into_config().expect("valid");
        assert_eq!(cfg.params.kp, Some(vec![100.0; 5]));
        assert_eq!(cfg.params.gains(), Gains::critically_damped(10.0));
        let mut bad = args;
        bad.natural_frequency = Some(f64::NAN);
        assert!(bad.into_config().is_err());
    }
}
