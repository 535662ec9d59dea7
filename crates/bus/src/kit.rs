//! The service kit: what every wmra service repeats, written once.
//!
//! - [`ServiceParams`]: a service's TOML parameters (every key optional, unknown keys refused),
//!   with one loader and one error type [`ParamsError`] (`io`, `parse`, `invalid {field, value,
//!   bound}`); each service writes only its fields and its `validate`.
//! - [`ServiceArgs`]: the flags every service takes (Zenoh, `--model`, `--params`,
//!   `--instance`), flattened into each service's own `Args`; [`ServiceArgs::load`] reads the
//!   files into a [`ServiceConfig`].
//! - [`serve`]: a service's `main`: open the session, run until the run ends or Ctrl-C /
//!   SIGTERM, close the session.
//! - [`refused`]: the Event for a payload refused on a key.

use std::future::Future;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::de::DeserializeOwned;
use wmra_model::chain::Chain;
use wmra_proto::topics::{validate_name, Topics};

use crate::{EventSpec, ZenohArgs};

/// A parameter file or value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("{service} params {path}: {message}")]
    Io {
        /// Service name.
        service: &'static str,
        /// The file.
        path: String,
        /// The I/O error.
        message: String,
    },
    /// The TOML did not parse into parameters (unknown key, wrong type, ...).
    #[error("{service} params: {detail}")]
    Parse {
        /// Service name.
        service: &'static str,
        /// The parser's message (names the key and line).
        detail: String,
    },
    /// A value is outside its bound.
    #[error("{service} params: {field} = {value} is invalid: must be {bound}")]
    Invalid {
        /// Service name.
        service: &'static str,
        /// The parameter, e.g. `kp[2]`.
        field: String,
        /// Its value as given.
        value: String,
        /// The bound, in words.
        bound: String,
    },
}

impl ParamsError {
    /// An `Invalid` error.
    pub fn invalid(
        service: &'static str,
        field: impl Into<String>,
        value: impl std::fmt::Display,
        bound: impl Into<String>,
    ) -> Self {
        Self::Invalid {
            service,
            field: field.into(),
            value: value.to_string(),
            bound: bound.into(),
        }
    }

    /// The field named by an `Invalid` error.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// A service's parameters: a TOML file whose keys are all optional.
pub trait ServiceParams: Sized + Default + DeserializeOwned {
    /// The service's name in errors (`plant`, `planner`, ...).
    const SERVICE: &'static str;

    /// Check every bound (some depend on the model: the plant's initial pose).
    fn validate(&self, model: &Chain) -> Result<(), ParamsError>;

    /// An `Invalid` error of this service.
    fn invalid(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        bound: impl Into<String>,
    ) -> ParamsError {
        ParamsError::invalid(Self::SERVICE, field, value, bound)
    }

    /// `v` must be finite and in `(lo, hi]`.
    fn in_range(field: &str, v: f64, lo_open: f64, hi: f64) -> Result<(), ParamsError> {
        if v.is_finite() && v > lo_open && v <= hi {
            Ok(())
        } else {
            Err(Self::invalid(field, v, format!("in ({lo_open}, {hi}]")))
        }
    }

    /// Parse TOML text (not validated: flags may still override it).
    fn parse(text: &str) -> Result<Self, ParamsError> {
        toml::from_str(text).map_err(|e| ParamsError::Parse {
            service: Self::SERVICE,
            detail: e.to_string(),
        })
    }

    /// Parse and validate TOML text.
    fn from_toml_str(text: &str, model: &Chain) -> Result<Self, ParamsError> {
        let p = Self::parse(text)?;
        p.validate(model)?;
        Ok(p)
    }

    /// Read and parse a file (not validated).
    fn read(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|e| ParamsError::Io {
            service: Self::SERVICE,
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse(&text)
    }

    /// The file's parameters, or the defaults without one (not validated).
    fn load(path: Option<&Path>) -> Result<Self, ParamsError> {
        match path {
            Some(p) => Self::read(p),
            None => Ok(Self::default()),
        }
    }
}

/// Everything a service's `run` needs besides the session and the shutdown signal.
#[derive(Debug, Clone)]
pub struct ServiceConfig<P> {
    /// The run's key expressions.
    pub topics: Topics,
    /// Instance name (liveliness token `alive/<service>/<instance>`; for a planner, the name
    /// goals address it by).
    pub instance: String,
    /// The arm.
    pub model: Chain,
    /// The service's parameters.
    pub params: P,
}

/// The flags every service takes.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ServiceArgs {
    /// Zenoh flags and the run id.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Model file (TOML); default: the built-in uArm-like model (docs/model.md). Its optional
    /// `[track]` (lines and arcs) and `[rail]` (5 DOF) sections make the chain (docs/model.md).
    #[arg(long, value_name = "FILE.toml")]
    pub model: Option<PathBuf>,
    /// Parameter file (TOML) of this service; the flags override it.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// Instance name (default: `main`; for a planner, `default`).
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
}

impl ServiceArgs {
    /// Read the model and the parameter file (`apply` then sets the service's own flags) and
    /// validate everything, naming the flag or key at fault.
    pub fn load<P: ServiceParams>(
        &self,
        default_instance: &str,
        apply: impl FnOnce(&mut P),
    ) -> anyhow::Result<ServiceConfig<P>> {
        let topics = self.zenoh.topics()?;
        let model = Chain::from_optional_file(self.model.as_deref()).context("--model")?;
        let mut params = P::load(self.params.as_deref()).with_context(|| match &self.params {
            Some(p) => format!("--params {}", p.display()),
            None => "defaults".to_string(),
        })?;
        apply(&mut params);
        params.validate(&model)?;
        let instance = self
            .instance
            .clone()
            .unwrap_or_else(|| default_instance.to_string());
        validate_name(&instance).context("--instance")?;
        Ok(ServiceConfig {
            topics,
            instance,
            model,
            params,
        })
    }
}

/// A service as a program: open the session from `zenoh`, run `service` with it and a
/// shutdown future that resolves on Ctrl-C / SIGTERM, then close the session.
pub async fn serve<T, F, Fut>(zenoh: &ZenohArgs, service: F) -> anyhow::Result<T>
where
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: Future<Output = anyhow::Result<T>>,
{
    let session = zenoh.open().await.context("opening the Zenoh session")?;
    let result = service(session.clone()).await;
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// The Event for a payload refused on `key` (the reason names the field or the decode error):
/// a refusal, rate-limited per code and key.
pub fn refused(key: &str, e: &impl std::fmt::Display, code: &'static str) -> EventSpec<'static> {
    EventSpec::warn(code, format!("refused a message on {key}: {e}")).folded_on(key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct P {
        gain: f64,
    }
    impl ServiceParams for P {
        const SERVICE: &'static str = "test";
        fn validate(&self, _: &Chain) -> Result<(), ParamsError> {
            Self::in_range("gain", self.gain, 0.0, 10.0)
        }
    }

    #[test]
    fn loader_names_the_service_field_and_bound() {
        let m = Chain::default();
        assert_eq!(P::from_toml_str("gain = 2.0", &m).expect("ok").gain, 2.0);
        let e = P::from_toml_str("gain = 20.0", &m).expect_err("bound");
        assert_eq!(e.field(), Some("gain"));
        assert_eq!(
            e.to_string(),
            "test params: gain = 20 is invalid: must be in (0, 10]"
        );
        let e = P::parse("gian = 1.0").expect_err("unknown key");
        assert!(matches!(e, ParamsError::Parse { .. }), "{e}");
        assert!(e.to_string().contains("gian"), "{e}");
        let e = P::read(Path::new("/nonexistent/p.toml")).expect_err("io");
        assert!(matches!(e, ParamsError::Io { .. }), "{e}");
    }

    #[test]
    fn args_load_and_validate() {
        let a = ServiceArgs {
            zenoh: ZenohArgs::loopback("r", vec![], vec![]),
            ..Default::default()
        };
        let cfg = a
            .load::<P>("main", |p| p.gain = 1.0)
            .expect("valid after the override");
        assert_eq!((cfg.instance.as_str(), cfg.params.gain), ("main", 1.0));
        let e = a
            .load::<P>("main", |_| {})
            .expect_err("gain 0 is out of bounds");
        assert!(format!("{e:#}").contains("gain = 0"), "{e:#}");
        let bad = ServiceArgs {
            instance: Some("a/b".into()),
            ..a
        };
        assert!(format!(
            "{:#}",
            bad.load::<P>("main", |p| p.gain = 1.0).expect_err("name")
        )
        .contains("--instance"));
    }
}
