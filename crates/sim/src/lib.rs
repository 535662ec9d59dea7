//! `wmra-sim`: the run API — one goal from the default start to its end, with every service of
//! the co-simulation, as a library. What `wmra run`, `wmra sweep`, `wmra report`, the bench
//! and chaos harness and the tests call.
//!
//! - [`embedded`]: [`RunOptions`] and [`RunReport`]; `wmra run`, the four services in one
//!   process over loopback Zenoh (one session, or a mesh of sessions), with the run's goal
//!   ([`embedded::run_goal`]).
//! - [`fused`]: `wmra run --fused`, the services' own I/O-free cores in one loop, no bus (the
//!   same record, byte for byte).
//! - [`goal`]: the goal client: send a goal on a run's bus and wait, bounded, for its admission
//!   or its end.
//!
//! [`parse_xyz`] reads a point `X,Y,Z` (metres) as every command line types it; [`f64_in`] and
//! [`seconds`] are the parsers of bounded numbers and waits, so a flag's bound is clap's error.

pub mod embedded;
pub mod fused;
pub mod goal;

pub use embedded::{RunOptions, RunReport};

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

/// A flag's parser for a number in `(lo, hi]` (`open_lo`) or `[lo, hi]`: the bound is clap's
/// error, before anything runs.
pub fn f64_in(
    lo: f64,
    hi: f64,
    open_lo: bool,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("{s:?} is not a number"))?;
        let above = if open_lo { v > lo } else { v >= lo };
        if v.is_finite() && above && v <= hi {
            Ok(v)
        } else {
            Err(format!(
                "{} must be in {}{lo}, {hi}]",
                s.trim(),
                if open_lo { "(" } else { "[" }
            ))
        }
    }
}

/// The longest wait a flag takes: a year, in seconds.
pub const MAX_WAIT_SECONDS: f64 = 365.0 * 86_400.0;

/// A flag's parser for a wait in seconds: in `(0, MAX_WAIT_SECONDS]`.
pub fn seconds(s: &str) -> Result<f64, String> {
    f64_in(0.0, MAX_WAIT_SECONDS, true)(s)
}

/// A flag's parser for a goal's duration in seconds: in `(0, MAX_GOAL_DURATION]`, the bound
/// every goal is checked against (`wmra_proto::check`).
pub fn goal_duration(s: &str) -> Result<f64, String> {
    f64_in(0.0, wmra_proto::check::MAX_GOAL_DURATION, true)(s)
}
