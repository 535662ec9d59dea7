//! `wmra-harness`: what drives the co-simulation from outside to test and measure it.
//!
//! - [`procs`]: service processes on a loopback mesh, with their logs.
//! - [`routed`]: runs whose services are processes on one Zenoh router.
//! - [`storm`]: a client publishing random bytes and wrong-but-valid messages on a run's keys.
//! - [`soak`]: `wmra bench soak`, a long lockstep run: memory, rate at start and end, lines.
//! - [`chaos`]: `wmra chaos FILE.toml`, the run as processes under a fault script (kills,
//!   pauses, drops, delays, corrupt payloads), with the same record.
//! - [`bench`]: `wmra bench model`, `wmra bench lockstep`, `wmra bench fused`.

pub mod bench;
pub mod chaos;
pub mod procs;
pub mod routed;
pub mod soak;
pub mod storm;
