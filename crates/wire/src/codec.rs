//! The one conversion between [`wmra_model::trajectory::Trajectory`] and its wire form
//! [`v1::Trajectory`], beside the schema: every planner encodes with it and the dynamics service
//! (and the bridge) decode with it, so that planner and controller agree on every coefficient.
//!
//! Encoding writes all six coefficients of every polynomial, so a roundtrip is bit-exact.
//! Decoding accepts at most six (missing high-order ones are zero) and refuses anything that
//! is not a well-formed trajectory, naming the field and the bound.

use wmra_model::trajectory::{Poly, Segment, Trajectory, SLOTS};
use wmra_model::Vector5;
use wmra_proto::check::{self, FieldError};
use wmra_proto::v1;

/// Most segments a decoded trajectory may have (64 via points + the target, with room to spare).
pub const MAX_SEGMENTS: usize = 1024;

/// Relative tolerance of the contiguity check `segments[k + 1].t0 == segments[k].t0 +
/// segments[k].duration`: `1e-9 * max(1, |t|)` seconds.
pub const CONTIGUITY_TOLERANCE: f64 = 1e-9;

/// Most coefficients per polynomial: the model's polynomials are at most quintic.
pub const MAX_COEFFS: usize = 6;

/// The wire form of `trajectory` for a model of `dof` coordinates (4, or 5 with the rail),
/// with `target_q` the joint target at its end: `dof` polynomials a segment, `dof` entries.
pub fn trajectory_to_proto(
    trajectory: &Trajectory,
    target_q: &Vector5<f64>,
    dof: usize,
) -> v1::Trajectory {
    v1::Trajectory {
        segments: trajectory
            .segments
            .iter()
            .map(|s| v1::Segment {
                t0: s.t0,
                duration: s.duration,
                joints: s
                    .joints
                    .iter()
                    .take(dof)
                    .map(|p| v1::Polynomial {
                        coeffs: p.coeffs.to_vec(),
                    })
                    .collect(),
            })
            .collect(),
        target_q: target_q.as_slice()[..dof].to_vec(),
    }
}

/// Decode and check a wire trajectory: at least one and at most [`MAX_SEGMENTS`] segments,
/// each with a finite `t0`, a finite duration > 0, exactly `dof` polynomials (the model's DOF
/// count: 4, or 5 with the rail) of at most [`MAX_COEFFS`] finite coefficients, segments
/// contiguous in time (to [`CONTIGUITY_TOLERANCE`]), and `target_q` a joint vector of `dof`
/// finite entries. Slot 4 of a 4-DOF trajectory is the zero polynomial.
pub fn trajectory_from_proto(msg: &v1::Trajectory, dof: usize) -> Result<Trajectory, FieldError> {
    check::joints("Trajectory.target_q", &msg.target_q, dof)?;
    if msg.segments.is_empty() {
        return Err(FieldError::new(
            "Trajectory.segments",
            "has 0 segments, expected at least 1",
        ));
    }
    if msg.segments.len() > MAX_SEGMENTS {
        return Err(FieldError::new(
            "Trajectory.segments",
            format!(
                "has {} segments, at most {MAX_SEGMENTS}",
                msg.segments.len()
            ),
        ));
    }
    let mut segments = Vec::with_capacity(msg.segments.len());
    let mut prev_end: Option<f64> = None;
    for (k, s) in msg.segments.iter().enumerate() {
        let field = format!("Trajectory.segments[{k}]");
        let t0 = check::finite(&format!("{field}.t0"), s.t0)?;
        let duration = check::finite(&format!("{field}.duration"), s.duration)?;
        if duration <= 0.0 {
            return Err(FieldError::new(
                format!("{field}.duration"),
                format!("is {duration} s, must be > 0"),
            ));
        }
        if let Some(end) = prev_end {
            let tol = CONTIGUITY_TOLERANCE * end.abs().max(1.0);
            if (t0 - end).abs() > tol {
                return Err(FieldError::new(
                    format!("{field}.t0"),
                    format!(
                        "is {t0} s, must equal the previous segment's end {end} s (to {tol:e} s)"
                    ),
                ));
            }
        }
        if s.joints.len() != dof {
            return Err(FieldError::new(
                format!("{field}.joints"),
                format!(
                    "has {} polynomials, expected {dof} {}",
                    s.joints.len(),
                    check::joint_list(dof)
                ),
            ));
        }
        let mut joints = [Poly::new([0.0; MAX_COEFFS]); SLOTS];
        for (j, (out, p)) in joints.iter_mut().zip(&s.joints).enumerate() {
            let pfield = format!("{field}.joints[{j}].coeffs");
            if p.coeffs.len() > MAX_COEFFS {
                return Err(FieldError::new(
                    &pfield,
                    format!("has {} coefficients, at most {MAX_COEFFS}", p.coeffs.len()),
                ));
            }
            for (i, c) in p.coeffs.iter().enumerate() {
                out.coeffs[i] = check::finite(&format!("{pfield}[{i}]"), *c)?;
            }
        }
        let end = t0 + duration;
        if !end.is_finite() {
            return Err(FieldError::new(
                format!("{field}.duration"),
                format!("t0 + duration = {end}, must be finite"),
            ));
        }
        prev_end = Some(end);
        segments.push(Segment {
            t0,
            duration,
            joints,
        });
    }
    Ok(Trajectory { segments })
}

#[cfg(test)]
mod tests {
    use super::*;
    use wmra_model::trajectory::ViaKind;

    fn sample_trajectory() -> Trajectory {
        let pts = [
            Vector5::new(0.1, 0.2, 0.5, 0.0, 0.0),
            Vector5::new(0.6, 0.4, 0.9, 0.1, 0.0),
            Vector5::new(1.2, 0.3, 1.4, 0.3, 0.0),
        ];
        Trajectory::via_points(0.25, &pts, &[0.7, 1.1], ViaKind::Quintic).expect("valid")
    }

    #[test]
    fn roundtrip_is_bit_exact() {
        let tr = sample_trajectory();
        let target = Vector5::new(1.2, 0.3, 1.4, 0.3, 0.0);
        let msg = trajectory_to_proto(&tr, &target, 4);
        assert_eq!(msg.segments.len(), 2);
        assert!(msg.segments.iter().all(|s| s.joints.len() == 4));
        assert_eq!(msg.target_q, vec![1.2, 0.3, 1.4, 0.3]);
        let back = trajectory_from_proto(&msg, 4).expect("decodes");
        assert_eq!(back, tr);
        // Through bytes as well.
        let bytes = prost::Message::encode_to_vec(&msg);
        let again: v1::Trajectory = prost::Message::decode(&bytes[..]).expect("prost");
        assert_eq!(trajectory_from_proto(&again, 4).expect("decodes"), tr);
    }

    #[test]
    fn short_polynomials_are_zero_padded() {
        let mut msg = trajectory_to_proto(&sample_trajectory(), &Vector5::zeros(), 4);
        msg.segments[0].joints[2].coeffs.truncate(2);
        let tr = trajectory_from_proto(&msg, 4).expect("decodes");
        assert_eq!(tr.segments[0].joints[2].coeffs[2..], [0.0; 4]);
    }

    #[test]
    fn malformed_trajectories_name_the_field() {
        let good = trajectory_to_proto(&sample_trajectory(), &Vector5::zeros(), 4);
        type Mutation = Box<dyn Fn(&mut v1::Trajectory)>;
        let cases: Vec<(Mutation, &str, &str)> = vec![
            (
                Box::new(|m| m.segments.clear()),
                "Trajectory.segments",
                "at least 1",
            ),
            (
                Box::new(|m| {
                    m.segments[1].joints.pop();
                }),
                "Trajectory.segments[1].joints",
                "expected 4",
            ),
            (
                Box::new(|m| m.segments[0].joints[1].coeffs.push(1.0)),
                "Trajectory.segments[0].joints[1].coeffs",
                "at most 6",
            ),
            (
                Box::new(|m| m.segments[0].joints[3].coeffs[4] = f64::NAN),
                "Trajectory.segments[0].joints[3].coeffs[4]",
                "finite",
            ),
            (
                Box::new(|m| m.segments[1].duration = 0.0),
                "Trajectory.segments[1].duration",
                "> 0",
            ),
            (
                Box::new(|m| m.segments[0].duration = -1.0),
                "Trajectory.segments[0].duration",
                "> 0",
            ),
            (
                Box::new(|m| m.segments[1].t0 += 1e-3),
                "Trajectory.segments[1].t0",
                "previous segment's end",
            ),
            (
                Box::new(|m| m.segments[0].t0 = f64::INFINITY),
                "Trajectory.segments[0].t0",
                "finite",
            ),
            (
                Box::new(|m| m.target_q.truncate(3)),
                "Trajectory.target_q",
                "expected 4",
            ),
        ];
        for (mutate, field, bound) in cases {
            let mut m = good.clone();
            mutate(&mut m);
            let e = trajectory_from_proto(&m, 4).expect_err(field);
            assert_eq!(e.field, field, "{e}");
            assert!(e.problem.contains(bound), "{e}");
        }
    }
}
