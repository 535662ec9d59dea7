//! `wmra`: the command line of the wheelchair-mounted robotic arm co-simulation.
//!
//! - [`cli`]: the command line and its dispatch to the command modules:
//! - [`run_cmd`]: `wmra run`, one goal with every service in this process (or `--fused`).
//! - [`goal_cmd`]: `wmra goal`, a client sending a goal to a running system.
//! - [`urdf_cmd`]: `wmra urdf`.
//! - [`bench_cmd`]: `wmra bench ...` (the measurements are `wmra-harness`'s).
//! - [`args`]: argument pieces several subcommands share (the model selection).
//! - [`planners_cmd`]: `wmra planners`, the planners alive on a run and what they accept.
//! - [`diff_cmd`]: `wmra diff`, two records compared bit for bit.
//! - [`export_cmd`]: `wmra export`, a record as MCAP.
//! - [`fmu_cmd`]: `wmra fmu`, the FMI 2.0 co-simulation units (crate `wmra-fmu`).
//! - [`model_cmd`]: `wmra model`, JSON lines to the model core.
//! - [`fuzz`]: `wmra fuzz`, the seeded structure-aware fuzz driver of every decoder and loader.
//! - [`router_cmd`]: `wmra router`, a Zenoh router that outlives runs (across machines).
//! - [`pki`]: `wmra pki init`, mutual-TLS certificates and the secured router's access control.
//! - [`workspace_cmd`]: `wmra workspace`.
//! - [`report_cmd`]: `wmra report`, the paper's figures and numbers (crate `wmra-report`).
//! - [`sweep`]: `wmra sweep`, many fused runs from one file in parallel, a results table.
//!
//! The run API (embedded and fused runs, the goal client) is the crate `wmra-sim`; service
//! processes, routed runs, storms, soak, chaos and the benches are `wmra-harness`. The services
//! themselves are the crates `wmra-planner`, `wmra-dynamics`, `wmra-plant`,
//! `wmra-bridge`; the numeric core is `wmra-model`; see ARCHITECTURE.md.

pub mod args;
pub mod bench_cmd;
pub mod cli;
pub mod diff_cmd;
pub mod export_cmd;
pub mod fmu_cmd;
pub mod fuzz;
pub mod goal_cmd;
pub mod model_cmd;
pub mod pki;
pub mod planners_cmd;
pub mod report_cmd;
pub mod router_cmd;
pub mod run_cmd;
pub mod sweep;
pub mod urdf_cmd;
pub mod workspace_cmd;
