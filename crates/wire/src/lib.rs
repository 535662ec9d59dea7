//! `wmra-wire`: the conversion between the model's types and their wire form, between the
//! contract (`wmra-proto`, which knows no model) and the math (`wmra-model`, which knows no
//! wire).
//!
//! - [`codec`]: the one conversion between a [`wmra_model::trajectory::Trajectory`] and its
//!   wire form, bit-exact both ways;
//! - [`plan`]: the check of a PlanResult ([`plan_result`]), which decodes its trajectory.

pub mod codec;
pub mod plan;

pub use codec::{trajectory_from_proto, trajectory_to_proto};
pub use plan::{plan_result, PlanOutcome, PlanView};
