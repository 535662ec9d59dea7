//! `wmra`: the command line of the wheelchair-mounted robotic arm co-simulation.
//!
//! - [`cli`]: the argument definitions and the dispatch of every subcommand.
//! - [`args`]: argument pieces several subcommands share (the model selection).
//! - [`embedded`]: `wmra run`, all four services in one process over loopback Zenoh.
//! - [`goal`]: `wmra goal`, a client sending a goal to a running system.
//! - [`model_cmd`]: `wmra model`, JSON lines to the model core.
//! - [`bench`]: `wmra bench model`, `wmra bench lockstep`.
//! - [`procs`]: service processes on a loopback mesh (bench and tests).
//! - [`workspace_cmd`]: `wmra workspace`.
//! - [`report_cmd`]: `wmra report`, the paper's figures and numbers (crate `wmra-report`).
//! - [`sweep`]: `wmra sweep`, many fused runs from one file in parallel, a results table.
//!
//! The services themselves are the crates `wmra-planner`, `wmra-dynamics`, `wmra-plant`,
//! `wmra-bridge`; the numeric core is `wmra-model`; see ARCHITECTURE.md.

pub mod args;
pub mod bench;
pub mod cli;
pub mod embedded;
pub mod fused;
pub mod goal;
pub mod model_cmd;
pub mod planners_cmd;
pub mod procs;
pub mod report_cmd;
pub mod sweep;
pub mod workspace_cmd;
