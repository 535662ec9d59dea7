//! Argument pieces shared by several subcommands (`model`, `urdf`, `bench`, `workspace`,
//! `report`, `chaos`): the model selection and the parsing of a point `X,Y,Z`. [`crate::cli`] flattens them into its commands; the command
//! modules read them, so the dependency runs one way, cli → commands → args.

use std::path::{Path, PathBuf};

use anyhow::Context;
use wmra_model::chain::Chain;

/// `--model FILE.toml` selecting a model.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Model file (TOML, see docs/model.md: the arm, an optional `[track]` of lines and arcs,
    /// an optional `[rail]`); default: the uArm-like arm on its straight 0.54 m track.
    #[arg(long, visible_alias = "model", value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

impl ModelArgs {
    /// Load the model.
    pub fn load(&self) -> anyhow::Result<Chain> {
        load_chain(self.config.as_deref())
    }
}

/// The model of `path` (a model file with optional `[track]` and `[rail]`), or the default
/// model (the straight track, no rail).
pub(crate) fn load_chain(path: Option<&Path>) -> anyhow::Result<Chain> {
    Chain::from_optional_file(path).context("model")
}

/// Parse `X,Y,Z` (metres).
pub fn parse_xyz(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "{s:?}: expected three comma-separated numbers X,Y,Z in metres"
        ));
    }
    let mut out = [0.0; 3];
    for (i, (o, p)) in out.iter_mut().zip(&parts).enumerate() {
        let v: f64 = p
            .parse()
            .map_err(|_| format!("{s:?}: {} = {p:?} is not a number", ["X", "Y", "Z"][i]))?;
        if !v.is_finite() || v.abs() > 100.0 {
            return Err(format!(
                "{s:?}: {} = {v} must be finite and within ±100 m",
                ["X", "Y", "Z"][i]
            ));
        }
        *o = v;
    }
    Ok(out)
}
