//! `wmra-model`: the pure numeric core of wmra — the paper's 3R arm riding a track on a
//! wheelchair. No async, no I/O, no Zenoh: functions of explicit state, SI units throughout,
//! coordinates ordered `Theta = [theta1, theta2, theta3, y_b]`.
//!
//! Modules:
//! - [`model`]: parameters (Table 1/2 geometry and limits, inertias), TOML loading, validation.
//! - [`kinematics`]: forward kinematics (eq. 1-3), every joint frame, the tool Jacobian.
//! - [`ik`]: closed-form inverse kinematics (eq. 4-15, corrected), branches, track redundancy.
//! - [`trajectory`]: cubic (eq. 16-26), cubic with end velocities, quintic, via points.
//! - [`dynamics`]: M(Theta), V(Theta, Theta-dot), G(Theta) and inverse/forward dynamics
//!   (eq. 27-34), in closed form; [`chain::rnea`] is the independent Newton-Euler cross-check.
//! - [`integrator`]: the RK4 step, the physical end stops.
//! - [`workspace`]: the paper's workspace maps (Fig. 4-6) with their area and volume.
//! - [`urdf`]: URDF export of the same model.
//! - [`track`]: the track as a G1 chain of lines and arcs by arc length `s` (paper Fig. 13), its
//!   `[track]` section of the model file, the base frame `0T_B(s)` (axes turn with the tangent).
//! - [`chain`]: the arm on that track with an optional vertical rail `z_b` (the paper's
//!   "path in the Z direction"), `q = [theta1, theta2, theta3, s(, z_b)]`: FK, Jacobian, IK with
//!   the redundancy over `(s, z_b)` ([`chain::ik`]), dynamics ([`chain::dynamics`], checked by
//!   the independent Newton-Euler [`chain::rnea`]), RK4 and end stops ([`chain::integrator`]),
//!   reachable volumes and the reach of the floor and the mouth ([`chain::workspace`]). The
//!   straight track without a rail is the special case and runs the straight-track closed forms
//!   bit for bit.
//! - [`scene`]: the wheelchair, its seated user and the file's obstacles, the arm's collision
//!   shapes, and the signed distances between them (parry), for any chain.

pub mod chain;
pub mod dynamics;
mod dynamics_generated;
pub mod ik;
pub mod integrator;
pub mod kinematics;
pub mod model;
pub mod scene;
pub mod track;
pub mod trajectory;
pub mod urdf;
pub mod workspace;

pub use model::{
    Model, ModelError, ModelParams, Range, RigidBody, JOINT_NAMES, NDOF, THETA1, THETA2, THETA3,
    Y_B,
};
pub use nalgebra::{Matrix3x4, Matrix4, Vector3, Vector4, Vector5};
