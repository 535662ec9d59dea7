//! A planned trajectory drawn in Cartesian space (the paper's Fig. 7): the segments'
//! polynomials of a `v1::Trajectory` evaluated at sample times and mapped through the forward
//! kinematics of the chain (the arm on its track and rail).
//!
//! The evaluation is a few lines of Horner's rule over the message's own coefficients, so the
//! bridge draws exactly what the planner published without depending on the planner crate.

use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_proto::v1;

/// Check the parts the drawing relies on: every segment has `dof` polynomials of finite
/// coefficients and a finite, non-negative duration.
fn usable(traj: &v1::Trajectory, dof: usize) -> bool {
    !traj.segments.is_empty()
        && traj.segments.iter().all(|s| {
            s.t0.is_finite()
                && s.duration.is_finite()
                && s.duration >= 0.0
                && s.joints.len() == dof
                && s.joints
                    .iter()
                    .all(|p| !p.coeffs.is_empty() && p.coeffs.iter().all(|c| c.is_finite()))
        })
}

fn horner(coeffs: &[f64], s: f64) -> f64 {
    coeffs.iter().rev().fold(0.0, |acc, c| acc * s + c)
}

/// Joint position at sim time `t`: the last segment starting at or before `t` (the first one
/// before the start), its local time clamped to `[0, duration]`: the first `dof` slots of the
/// vector (the rest 0). `None` for an unusable trajectory (one without `dof` polynomials per
/// segment among them).
pub fn joints_at(traj: &v1::Trajectory, t: f64, dof: usize) -> Option<Vector5<f64>> {
    if !usable(traj, dof) || dof > 5 {
        return None;
    }
    let seg = traj
        .segments
        .iter()
        .rev()
        .find(|s| s.t0 <= t)
        .or_else(|| traj.segments.first())?;
    let s = (t - seg.t0).clamp(0.0, seg.duration);
    let mut q = Vector5::zeros();
    for (i, p) in seg.joints.iter().enumerate() {
        q[i] = horner(&p.coeffs, s);
    }
    Some(q)
}

/// Tool positions along the trajectory: `samples` evenly spaced times from the first
/// segment's start to the last one's end, plus every segment boundary. Empty when the
/// trajectory is unusable for `chain` (not `chain.dof()` polynomials per segment).
pub fn cartesian_path(chain: &Chain, traj: &v1::Trajectory, samples: usize) -> Vec<[f32; 3]> {
    let dof = chain.dof();
    if !usable(traj, dof) {
        return Vec::new();
    }
    let (Some(first), Some(last)) = (traj.segments.first(), traj.segments.last()) else {
        return Vec::new();
    };
    let t0 = first.t0;
    let t1 = (last.t0 + last.duration).max(t0);
    let n = samples.max(2);
    let mut times: Vec<f64> = (0..n)
        .map(|i| t0 + (t1 - t0) * i as f64 / (n - 1) as f64)
        .chain(traj.segments.iter().map(|s| s.t0))
        .collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    times
        .into_iter()
        .filter_map(|t| joints_at(traj, t, dof))
        .map(|q| {
            let p = chain.tool_position(&q);
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use wmra_model::{kinematics, Vector4};

    fn poly(c: &[f64]) -> v1::Polynomial {
        v1::Polynomial { coeffs: c.to_vec() }
    }

    /// The paper's cubic (eq. 20-26) from 0 to 1 rad on theta1 in 2 s, others constant.
    fn cubic() -> v1::Trajectory {
        let tf: f64 = 2.0;
        let b2 = 3.0 / (tf * tf);
        let b3 = -2.0 / (tf * tf * tf);
        v1::Trajectory {
            segments: vec![v1::Segment {
                t0: 1.0,
                duration: tf,
                joints: vec![
                    poly(&[0.0, 0.0, b2, b3]),
                    poly(&[0.5]),
                    poly(&[0.6]),
                    poly(&[0.1]),
                ],
            }],
            target_q: vec![1.0, 0.5, 0.6, 0.1],
        }
    }

    #[test]
    fn evaluates_the_cubic() {
        let tr = cubic();
        let q = joints_at(&tr, 1.0, 4).expect("usable");
        assert_relative_eq!(q[0], 0.0);
        let q = joints_at(&tr, 2.0, 4).expect("usable");
        assert_relative_eq!(q[0], 0.5, epsilon = 1e-12);
        let q = joints_at(&tr, 3.0, 4).expect("usable");
        assert_relative_eq!(q[0], 1.0, epsilon = 1e-12);
        // Past the end: held at the end.
        let q = joints_at(&tr, 10.0, 4).expect("usable");
        assert_relative_eq!(q[0], 1.0, epsilon = 1e-12);
        assert_relative_eq!(q[3], 0.1);
        assert_eq!(q[4], 0.0);
        // Four polynomials are not a 5-DOF trajectory.
        assert!(joints_at(&tr, 1.0, 5).is_none());
    }

    #[test]
    fn path_ends_at_the_target() {
        let c = Chain::default();
        let tr = cubic();
        let pts = cartesian_path(&c, &tr, 50);
        assert_eq!(pts.len(), 50);
        let want = kinematics::tool_position(c.model(), &Vector4::new(1.0, 0.5, 0.6, 0.1));
        let end = pts[pts.len() - 1];
        assert_relative_eq!(f64::from(end[0]), want.x, epsilon = 1e-6);
        assert_relative_eq!(f64::from(end[1]), want.y, epsilon = 1e-6);
        assert_relative_eq!(f64::from(end[2]), want.z, epsilon = 1e-6);
    }

    #[test]
    fn a_rail_path_goes_through_the_chain() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/models/around-chair-rail.toml");
        let c = Chain::from_file(&path).expect("model");
        let mut tr = cubic();
        // s across the first corner, z_b up the rail.
        tr.segments[0].joints[3] = poly(&[0.5, 0.05]);
        tr.segments[0].joints.push(poly(&[-0.2, 0.1]));
        let pts = cartesian_path(&c, &tr, 20);
        assert_eq!(pts.len(), 20);
        let q = joints_at(&tr, 3.0, 5).expect("usable");
        assert_relative_eq!(q[4], 0.0, epsilon = 1e-12);
        let want = c.tool_position(&q);
        let end = pts[pts.len() - 1];
        assert_relative_eq!(f64::from(end[0]), want.x, epsilon = 1e-6);
        assert_relative_eq!(f64::from(end[1]), want.y, epsilon = 1e-6);
        assert_relative_eq!(f64::from(end[2]), want.z, epsilon = 1e-6);
        // Four polynomials do not draw on the 5-DOF chain.
        assert!(cartesian_path(&c, &cubic(), 20).is_empty());
    }

    #[test]
    fn unusable_trajectories_draw_nothing() {
        let m = Chain::default();
        let mut tr = cubic();
        tr.segments[0].joints.pop();
        assert!(cartesian_path(&m, &tr, 10).is_empty());
        let mut tr = cubic();
        tr.segments[0].joints[0].coeffs[1] = f64::NAN;
        assert!(joints_at(&tr, 1.0, 4).is_none());
        assert!(cartesian_path(&m, &v1::Trajectory::default(), 10).is_empty());
    }
}
