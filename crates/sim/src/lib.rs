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
//! [`parse_xyz`] reads a point `X,Y,Z` (metres) as every command line types it.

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
