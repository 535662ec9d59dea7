//! `wmra`: the command line of the wheelchair-mounted robotic arm co-simulation.
//!
//! - [`cli`]: the argument definitions and the dispatch of every subcommand.
//! - [`args`]: argument pieces several subcommands share (the model selection).
//! - [`embedded`]: `wmra run`, all four services in one process over loopback Zenoh.
//! - [`fused`]: `wmra run --fused`, the same cores in one loop, no bus (the same record).
//! - [`chaos`]: `wmra chaos FILE.toml`, the run as processes under a fault script (kills,
//!   pauses, drops, delays, corrupt payloads) with the same record.
//! - [`goal`]: `wmra goal`, a client sending a goal to a running system.
//! - [`planners_cmd`]: `wmra planners`, the planners alive on a run and what they accept.
//! - [`diff_cmd`]: `wmra diff`, two records compared bit for bit.
//! - [`model_cmd`]: `wmra model`, JSON lines to the model core.
//! - [`fuzz`]: `wmra fuzz`, the seeded structure-aware fuzz driver of every decoder and loader.
//! - [`bench`]: `wmra bench model`, `wmra bench lockstep`, `wmra bench fused`.
//! - [`router_cmd`]: `wmra router`, a Zenoh router that outlives runs (across machines).
//! - [`pki`]: `wmra pki init`, mutual-TLS certificates and the secured router's access control.
//! - [`procs`]: service processes on a loopback mesh (bench and tests).
//! - [`soak`]: `wmra bench soak`, a long lockstep run: memory, rate at start and end, lines.
//! - [`routed`]: runs whose services are processes on one Zenoh router (load tests, soak).
//! - [`storm`]: a client publishing random bytes and wrong-but-valid messages on a run's keys.
//! - [`workspace_cmd`]: `wmra workspace`.
//! - [`report_cmd`]: `wmra report`, the paper's figures and numbers (crate `wmra-report`).
//! - [`sweep`]: `wmra sweep`, many fused runs from one file in parallel, a results table.
//!
//! The services themselves are the crates `wmra-planner`, `wmra-dynamics`, `wmra-plant`,
//! `wmra-bridge`; the numeric core is `wmra-model`; see ARCHITECTURE.md.

pub mod args;
pub mod bench;
pub mod chaos;
pub mod cli;
pub mod diff_cmd;
pub mod embedded;
pub mod fused;
pub mod fuzz;
pub mod goal;
pub mod model_cmd;
pub mod pki;
pub mod planners_cmd;
pub mod procs;
pub mod report_cmd;
pub mod routed;
pub mod router_cmd;
pub mod soak;
pub mod storm;
pub mod sweep;
pub mod workspace_cmd;
