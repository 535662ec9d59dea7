//! Property tests: FK(IK(p)) = p, every branch reaches its target, the track policies keep
//! every limit and do what they say, the feasible track matches dense sampling.

use super::{deg, dist};
use nalgebra::{Vector3, Vector4};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use std::f64::consts::{FRAC_PI_2, PI};
use wmra_model::ik::{
    branches, feasible_track, normalize_angle, solve, solve_at, IkOptions, TrackPolicy,
};
use wmra_model::kinematics::{manipulability, tool_position};
use wmra_model::{Model, JOINT_NAMES, NDOF, THETA1, THETA2, THETA3, Y_B};

fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0x1c_0de),
        failure_persistence: None,
        ..Config::default()
    }
}

/// Configurations strictly inside Table 2's limits.
fn q_in_limits() -> impl Strategy<Value = Vector4<f64>> {
    (0.0..PI, 0.0..FRAC_PI_2, deg(10.0)..deg(120.0), 0.0..0.54f64)
        .prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d))
}

/// Any configuration, angles over a full turn.
fn q_any() -> impl Strategy<Value = Vector4<f64>> {
    (-PI..PI, -PI..PI, -PI..PI, -1.0..1.0f64).prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d))
}

/// Targets: half from in-limit poses (always feasible somewhere), half from a box around
/// the workspace (about one in six feasible).
fn targets() -> impl Strategy<Value = Vector3<f64>> {
    let m = Model::default();
    prop_oneof![
        q_in_limits().prop_map(move |q| tool_position(&m, &q)),
        (-0.35..0.35, -0.3..0.9, -0.25..0.45f64).prop_map(|(x, y, z)| Vector3::new(x, y, z)),
    ]
}

fn assert_in_limits(m: &Model, q: &Vector4<f64>) -> Result<(), TestCaseError> {
    for i in 0..NDOF {
        prop_assert!(
            m.limits().position[i].contains(q[i], 0.0),
            "{} = {} outside {:?}",
            JOINT_NAMES[i],
            q[i],
            m.limits().position[i]
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(256))]

    /// FK(IK(FK(q))) = FK(q) for q inside the limits, at the same y_b and with every policy.
    #[test]
    fn fk_of_ik_is_the_target(q in q_in_limits(), current in -0.2..0.8f64) {
        let m = Model::default();
        let p = tool_position(&m, &q);
        let at = solve_at(&m, &p, q[Y_B], true).expect("in-limit pose solves at its own y_b");
        prop_assert!(dist(&tool_position(&m, &at), &p) < 1e-9);
        assert_in_limits(&m, &at)?;
        // Inside Table 2 only one branch is in limits (s3 > 0, shoulder not flipped), so the
        // pose itself comes back.
        prop_assert!((at - q).abs().max() < 1e-7, "{at} vs {q}");
        for track in [TrackPolicy::Fixed(q[Y_B]), TrackPolicy::Nearest(current), TrackPolicy::Manipulability] {
            let sol = solve(&m, &p, &IkOptions { limits: true, track }).expect("reachable");
            prop_assert!(dist(&tool_position(&m, &sol), &p) < 1e-9, "{track:?}");
            assert_in_limits(&m, &sol)?;
        }
    }

    /// Every branch reproduces the target, is normalised, and one of them is the pose.
    #[test]
    fn every_branch_reaches_the_target(q in q_any()) {
        let m = Model::default();
        let p = tool_position(&m, &q);
        let all = branches(&m, &p, q[Y_B]);
        let mut found = false;
        for b in all {
            let b = b.expect("a pose's own target is within reach");
            prop_assert!(dist(&tool_position(&m, &b), &p) < 1e-9, "{b}");
            for j in [THETA1, THETA2, THETA3] {
                prop_assert!(b[j] > -PI && b[j] <= PI);
            }
            prop_assert_eq!(b[Y_B], q[Y_B]);
            let diff = (0..3).map(|j| normalize_angle(b[j] - q[j]).abs()).fold(0.0, f64::max);
            found |= diff < 1e-6;
        }
        // Away from the singularities the four branches include the pose itself.
        let g = m.geometry();
        let r = g.a2 * q[1].cos() + g.a3 * (q[1] + q[2]).cos();
        if q[2].sin().abs() > 1e-3 && r.abs() > 1e-3 {
            prop_assert!(found, "{q} not among {all:?}");
        }
        // With limits off, solve_at is the paper's branch.
        prop_assert_eq!(solve_at(&m, &p, q[Y_B], false).ok(), all[0]);
    }

    /// The policies keep every limit on random targets and do what they say.
    #[test]
    fn track_policies_respect_limits(target in targets(), current in -0.1..0.65f64) {
        let m = Model::default();
        let ivals = feasible_track(&m, &target, true).expect("finite");
        let nearest = solve(&m, &target, &IkOptions { limits: true, track: TrackPolicy::Nearest(current) });
        let best = solve(&m, &target, &IkOptions { limits: true, track: TrackPolicy::Manipulability });
        prop_assert_eq!(nearest.is_ok(), !ivals.is_empty());
        prop_assert_eq!(best.is_ok(), !ivals.is_empty());
        let (Ok(qn), Ok(qm)) = (nearest, best) else { return Ok(()); };
        for q in [qn, qm] {
            assert_in_limits(&m, &q)?;
            prop_assert!(dist(&tool_position(&m, &q), &target) < 1e-9);
            prop_assert!(ivals.iter().any(|r| r.contains(q[Y_B], 0.0)));
        }
        // Nearest: current if it works, else no feasible sample is closer.
        if solve_at(&m, &target, current, true).is_ok() {
            prop_assert_eq!(qn[Y_B], current);
        } else {
            let d = (qn[Y_B] - current).abs();
            for k in 0..=2000 {
                let y = 0.54 * k as f64 / 2000.0;
                if (y - current).abs() < d - 1e-9 {
                    prop_assert!(solve_at(&m, &target, y, true).is_err(), "{y} is closer than {}", qn[Y_B]);
                }
            }
        }
        // Manipulability: no feasible sample beats it.
        let mu = manipulability(&m, &qm);
        for k in 0..=2000 {
            let y = 0.54 * k as f64 / 2000.0;
            if let Ok(q) = solve_at(&m, &target, y, true) {
                prop_assert!(manipulability(&m, &q) <= mu + 1e-15, "y_b = {y} beats {}", qm[Y_B]);
            }
        }
    }

    /// The intervals agree with brute-force sampling of the track.
    #[test]
    fn feasible_track_matches_dense_sampling(target in targets()) {
        let m = Model::default();
        let ivals = feasible_track(&m, &target, true).expect("finite");
        for w in ivals.windows(2) {
            prop_assert!(w[0].max < w[1].min, "sorted and disjoint: {ivals:?}");
        }
        for r in &ivals {
            prop_assert!(r.min <= r.max);
            prop_assert!(solve_at(&m, &target, r.min, true).is_ok());
            prop_assert!(solve_at(&m, &target, r.max, true).is_ok());
        }
        for k in 0..=5000 {
            let y = 0.54 * k as f64 / 5000.0;
            let inside = ivals.iter().any(|r| r.contains(y, 0.0));
            let near_end = ivals.iter().any(|r| (y - r.min).abs() < 1e-9 || (y - r.max).abs() < 1e-9);
            if !near_end {
                prop_assert_eq!(inside, solve_at(&m, &target, y, true).is_ok(), "y_b = {}", y);
            }
        }
    }
}
