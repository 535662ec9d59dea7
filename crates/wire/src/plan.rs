//! The check of a PlanResult, the one message whose content is a model type (a trajectory):
//! what the dynamics service, the bridge and every planner's tests use.

use wmra_model::trajectory::Trajectory;
use wmra_model::Vector5;
use wmra_proto::check::{self, FieldError};
use wmra_proto::v1;
use wmra_proto::valid::{planner_of_source, rejection};

use crate::codec::trajectory_from_proto;

/// What a valid PlanResult says.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanOutcome {
    /// A trajectory to follow.
    Accepted {
        /// The trajectory.
        trajectory: Trajectory,
        /// Its joint target.
        target_q: Vector5<f64>,
    },
    /// A refusal.
    Rejected {
        /// Machine-readable reason.
        code: String,
        /// Human-readable reason.
        reason: String,
    },
}

/// A valid PlanResult's content.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanView {
    /// Run generation (`header.epoch`).
    pub epoch: u64,
    /// The planner's name, from `header.source` (`planner/<name>`), when it has that form.
    pub planner: Option<String>,
    /// Goal id.
    pub goal_id: u64,
    /// Admission step.
    pub step: u64,
    /// Trajectory or rejection.
    pub outcome: PlanOutcome,
}

/// Check a PlanResult: `goal_id` non-zero, `outcome` present, a trajectory valid as
/// [`crate::trajectory_from_proto`] says (1..=1024 contiguous segments of duration > 0, `dof`
/// polynomials of at most 6 finite coefficients, `target_q` `dof` finite entries), a rejection
/// with a code of 1..=64 characters and a reason of at most 4096.
pub fn plan_result(r: &v1::PlanResult, dof: usize) -> Result<PlanView, FieldError> {
    if r.goal_id == 0 {
        return Err(FieldError::new(
            "PlanResult.goal_id",
            "is 0, must be non-zero",
        ));
    }
    let outcome = match &r.outcome {
        None => {
            return Err(FieldError::new(
                "PlanResult.outcome",
                "is missing: expected a trajectory or a rejection",
            ))
        }
        Some(v1::plan_result::Outcome::Rejected(rej)) => {
            let (code, reason) = rejection("PlanResult.rejected", rej)?;
            PlanOutcome::Rejected { code, reason }
        }
        Some(v1::plan_result::Outcome::Trajectory(t)) => {
            let trajectory = trajectory_from_proto(t, dof).map_err(|e| {
                let rest = e.field.strip_prefix("Trajectory").unwrap_or(&e.field);
                FieldError::new(format!("PlanResult.trajectory{rest}"), e.problem)
            })?;
            let target_q = check::joints("PlanResult.trajectory.target_q", &t.target_q, dof)?;
            PlanOutcome::Accepted {
                trajectory,
                target_q,
            }
        }
    };
    if let Some(info) = &r.info {
        if info.timing.chars().count() > 64 {
            return Err(FieldError::new(
                "PlanResult.info.timing",
                format!("has {} characters, at most 64", info.timing.chars().count()),
            ));
        }
        if !info.peak_effort_ratio.is_empty() {
            let v = check::joints(
                "PlanResult.info.peak_effort_ratio",
                &info.peak_effort_ratio,
                dof,
            )?;
            if let Some(i) = v.iter().position(|x| *x < 0.0) {
                return Err(FieldError::new(
                    format!("PlanResult.info.peak_effort_ratio[{i}]"),
                    format!("is {}, must be >= 0", v[i]),
                ));
            }
        }
    }
    Ok(PlanView {
        epoch: wmra_proto::epoch_of(r),
        planner: r.header.as_ref().and_then(|h| planner_of_source(&h.source)),
        goal_id: r.goal_id,
        step: r.step,
        outcome,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_results() {
        let r = v1::PlanResult {
            header: Some(wmra_proto::header_in("planner/line", 9)),
            goal_id: 2,
            step: 0,
            outcome: Some(v1::plan_result::Outcome::Rejected(v1::Rejection {
                code: "out_of_reach".into(),
                reason: "far".into(),
            })),
            info: None,
        };
        let v = plan_result(&r, 4).expect("valid");
        assert_eq!(v.planner.as_deref(), Some("line"));
        assert_eq!(v.epoch, 9);
        let mut bad = r.clone();
        bad.outcome = Some(v1::plan_result::Outcome::Rejected(v1::Rejection::default()));
        assert_eq!(
            plan_result(&bad, 4).expect_err("empty code").field,
            "PlanResult.rejected.code"
        );
    }

    /// The trajectory limits are written in the .proto beside their fields.
    #[test]
    fn the_proto_states_the_trajectory_limits() {
        let text = include_str!("../../../proto/wmra/v1/wmra.proto");
        let needles = [
            format!("At most {} coefficients", crate::codec::MAX_COEFFS),
            format!("1 to {} segments", crate::codec::MAX_SEGMENTS),
            format!("{:e}", crate::codec::CONTIGUITY_TOLERANCE).replace("e-9", "e-9·max(1, |t|)"),
        ];
        for n in needles {
            assert!(text.contains(&n), "wmra.proto does not state {n:?}");
        }
    }
}
