//! The paper's derivation (eq. 12 and the corrected eq. 13) and its two points Pos1 and Pos2.

use super::{deg, dist, pos1, pos2};
use approx::assert_abs_diff_eq;
use nalgebra::Vector4;
use wmra_model::ik::{feasible_track, solve, solve_at, IkError, IkOptions};
use wmra_model::kinematics::tool_position;
use wmra_model::{Model, THETA2, THETA3, Y_B};

#[test]
fn derivation_is_eq12_and_corrected_eq13() {
    let m = Model::default();
    let g = *m.geometry();
    let q = Vector4::new(0.4, 0.3, 1.1, 0.2);
    let p = tool_position(&m, &q);
    let (u, w) = (p.y - q[Y_B], p.z - g.d1);
    let r = (p.x * p.x + u * u).sqrt();
    let (s3, c3) = q[THETA3].sin_cos();
    let d = g.a2 * g.a2 + g.a3 * g.a3 + 2.0 * g.a2 * g.a3 * c3;
    let c2 = (r * (g.a2 + g.a3 * c3) + w * g.a3 * s3) / d; // eq. 12
    let s2 = (w * (g.a2 + g.a3 * c3) - r * g.a3 * s3) / d; // eq. 13, corrected
    assert_abs_diff_eq!(c2, q[THETA2].cos(), epsilon = 1e-14);
    assert_abs_diff_eq!(s2, q[THETA2].sin(), epsilon = 1e-14);
}

#[test]
fn paper_eq13_is_wrong() {
    // eq. 13 as printed: s2 = ((Z - d1)(a2 + a3 c3) + r a3 s3) / D.
    let m = Model::default();
    let g = *m.geometry();
    let q = Vector4::new(0.0, 0.3, 1.1, 0.0);
    let p = tool_position(&m, &q);
    let (r, w) = (p.x, p.z - g.d1);
    let (s3, c3) = q[THETA3].sin_cos();
    let d = g.a2 * g.a2 + g.a3 * g.a3 + 2.0 * g.a2 * g.a3 * c3;
    let c2 = (r * (g.a2 + g.a3 * c3) + w * g.a3 * s3) / d;
    let s2_paper = (w * (g.a2 + g.a3 * c3) + r * g.a3 * s3) / d;
    let paper = Vector4::new(0.0, s2_paper.atan2(c2), q[THETA3], 0.0);
    // The printed sign misses the target by centimetres; ours is exact.
    assert!(dist(&tool_position(&m, &paper), &p) > 0.05);
    let ours = solve_at(&m, &p, 0.0, true).expect("in limits");
    assert!(dist(&tool_position(&m, &ours), &p) < 1e-12);
}

#[test]
fn paper_pos1_needs_theta3_zero() {
    let m = Model::default();
    // Pos1 = [31, 0, 10] cm is the stretched arm at y_b = 0: theta = [0, 0, 0].
    let free = solve_at(&m, &pos1(), 0.0, false).expect("limits off");
    assert_abs_diff_eq!(free, Vector4::zeros(), epsilon = 1e-7);
    assert!(dist(&tool_position(&m, &free), &pos1()) < 1e-12);
    // Every other y_b puts it out of reach (it is at a2 + a3 from the shoulder), and
    // theta3 = 0 is below Table 2's 10 deg.
    match solve_at(&m, &pos1(), 0.0, true) {
        Err(IkError::JointLimit {
            joint, value, min, ..
        }) => {
            assert_eq!(joint, "theta3");
            assert_abs_diff_eq!(value, 0.0, epsilon = 1e-6);
            assert_abs_diff_eq!(min, deg(10.0), epsilon = 1e-15);
        }
        other => panic!("expected a theta3 limit, got {other:?}"),
    }
    assert!(feasible_track(&m, &pos1(), true)
        .expect("finite")
        .is_empty());
    let err = solve(&m, &pos1(), &IkOptions::default()).expect_err("not in limits");
    let msg = err.to_string();
    assert!(matches!(err, IkError::NoTrackPosition { .. }), "{msg}");
    assert!(
        msg.contains("theta3") && msg.contains("10.000 deg"),
        "{msg}"
    );
    let far = solve_at(&m, &pos1(), 0.1, true).expect_err("out of reach at y_b = 0.1");
    assert!(matches!(far, IkError::OutOfReach { .. }));
    // Without limits only a sliver around y_b = 0 reaches it (REACH_TOLERANCE wide).
    let free_track = feasible_track(&m, &pos1(), false).expect("finite");
    assert_eq!(free_track.len(), 1);
    assert!(free_track[0].min.abs() < 1e-6 && free_track[0].max.abs() < 1e-6);
}

#[test]
fn paper_pos2_is_reachable_only_near_the_track_end() {
    let m = Model::default();
    // Pos2 = [25.1, 64.5, 17.5] cm is beyond reach from y_b = 0 ...
    let err = solve_at(&m, &pos2(), 0.0, true).expect_err("too far at y_b = 0");
    assert!(matches!(err, IkError::OutOfReach { by, .. } if by > 0.38));
    // ... reachable from y_b >= 0.4792 m, and within Table 2's limits for
    // y_b in [0.48146, 0.49710] m: below, theta3 < 10 deg; above, theta2 < 0.
    let ivals = feasible_track(&m, &pos2(), true).expect("finite");
    assert_eq!(ivals.len(), 1, "{ivals:?}");
    assert_abs_diff_eq!(ivals[0].min, 0.481_461_710, epsilon = 1e-8);
    assert_abs_diff_eq!(ivals[0].max, 0.497_101_785, epsilon = 1e-8);
    let lo = solve_at(&m, &pos2(), ivals[0].min, true).expect("feasible end");
    assert_abs_diff_eq!(lo[THETA3], deg(10.0), epsilon = 1e-9);
    let hi = solve_at(&m, &pos2(), ivals[0].max, true).expect("feasible end");
    assert_abs_diff_eq!(hi[THETA2], 0.0, epsilon = 1e-9);
    assert!(matches!(
        solve_at(&m, &pos2(), ivals[0].min - 1e-6, true),
        Err(IkError::JointLimit {
            joint: "theta3",
            ..
        })
    ));
    assert!(matches!(
        solve_at(&m, &pos2(), ivals[0].max + 1e-6, true),
        Err(IkError::JointLimit {
            joint: "theta2",
            ..
        })
    ));
    // Nearest(0) moves the carriage to the closest feasible end.
    let q = solve(&m, &pos2(), &IkOptions::default()).expect("feasible");
    assert_abs_diff_eq!(q[Y_B], ivals[0].min, epsilon = 0.0);
    assert!(dist(&tool_position(&m, &q), &pos2()) < 1e-12);
    // With the limits off every y_b from 0.47925 to 0.81075 m reaches it.
    let free = feasible_track(&m, &pos2(), false).expect("finite");
    assert_eq!(free.len(), 1);
    assert_abs_diff_eq!(free[0].min, 0.479_247_172, epsilon = 1e-8);
    assert_abs_diff_eq!(free[0].max, 0.810_752_828, epsilon = 1e-8);
    let q = solve_at(&m, &pos2(), 0.5, false).expect("limits off");
    assert!(dist(&tool_position(&m, &q), &pos2()) < 1e-12);
}
