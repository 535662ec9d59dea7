//! `wmra-fmu`: FMI 2.0 co-simulation units of wmra, built from the services' own cores.
//!
//! - `wmra_plant.fmu`: the plant alone ([`wmra_model::chain::integrator::plant_step`], the
//!   plant service's RK4 with end stops): the coordinates' torques and forces in; `q`, `q'`
//!   and the tool position out; parameters the initial `q`, `dt` and the sub-steps.
//! - `wmra_closed_loop.fmu`: one goal through the planner, the dynamics service and the plant
//!   ([`wmra_sim::fused::Loop`], the loop of `wmra run --fused`): the goal, duration, path
//!   kind and track policy as parameters; `q`, `q'`, `tau`, the tool, `done` and `success`
//!   out. At a communication point t = k dt its outputs are line k of the fused run's record.
//!
//! One binary serves both (the GUID names the unit); each FMU carries the model file it was
//! made for as its resource. [`description`] is the variable table and `modelDescription.xml`,
//! [`unit`] an instance in safe Rust, [`package`] writes the archives; the C functions are a
//! thin layer in `ffi.rs`, the crate's one module with unsafe code.

pub mod description;
mod ffi;
pub mod package;
pub mod unit;

pub use description::Kind;
pub use unit::{FmuError, Unit};
