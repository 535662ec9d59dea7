//! What the dynamics tests share: the pose they start from and the JointState the plant sends.

#![allow(dead_code)]

use wmra_model::Vector4;
use wmra_proto::v1;

/// A pose inside every limit.
pub fn q0() -> Vector4<f64> {
    Vector4::new(1.0, 0.6, 1.2, 0.2)
}

/// JointState `step` (t = step ms, epoch 0) at `(q, qd)`, admitting `admitted` (planner
/// `default`).
pub fn state(step: u64, q: Vector4<f64>, qd: Vector4<f64>, admitted: Vec<u64>) -> v1::JointState {
    v1::JointState {
        header: Some(wmra_proto::header("plant/main")),
        step,
        t: step as f64 * 1e-3,
        q: q.iter().copied().collect(),
        qd: qd.iter().copied().collect(),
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
