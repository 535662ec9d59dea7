//! What the dynamics tests share: the pose they start from and the JointState the plant sends.

#![allow(dead_code)]

use wmra_model::Vector5;
use wmra_proto::v1;

/// A pose inside every limit (of the straight-track 4-DOF model; slot 4 is 0).
pub fn q0() -> Vector5<f64> {
    Vector5::new(1.0, 0.6, 1.2, 0.2, 0.0)
}

/// The first four entries of `v`: a joint vector of the 4-DOF model on the wire.
pub fn list4(v: &Vector5<f64>) -> Vec<f64> {
    v.iter().take(4).copied().collect()
}

/// JointState `step` (t = step ms, epoch 0) at `(q, qd)` of the 4-DOF model, admitting
/// `admitted` (planner `default`).
pub fn state(step: u64, q: Vector5<f64>, qd: Vector5<f64>, admitted: Vec<u64>) -> v1::JointState {
    state_dof(step, q, qd, admitted, 4)
}

/// [`state`] for a model of `dof` coordinates (`dof` entries of `q` and `qd`).
pub fn state_dof(
    step: u64,
    q: Vector5<f64>,
    qd: Vector5<f64>,
    admitted: Vec<u64>,
    dof: usize,
) -> v1::JointState {
    v1::JointState {
        header: Some(wmra_proto::header("plant/main")),
        step,
        t: step as f64 * 1e-3,
        q: q.iter().take(dof).copied().collect(),
        qd: qd.iter().take(dof).copied().collect(),
        tool: None,
        admitted_goals: admitted
            .into_iter()
            .map(|goal_id| v1::AdmittedGoal {
                goal_id,
                planner: "default".into(),
                step,
            })
            .collect(),
        applied_tau: Vec::new(),
        latest_goal: None,
    }
}
