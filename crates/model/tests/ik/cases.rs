//! Errors that say what is wrong, limits modulo a turn, branch choice and the track policies on
//! hand-picked targets.

use super::{deg, dist};
use approx::assert_abs_diff_eq;
use nalgebra::{Vector3, Vector4};
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use wmra_model::ik::{
    branches, feasible_track, fit_to_limits, normalize_angle, solve, solve_at, IkError, IkOptions,
    TrackPolicy,
};
use wmra_model::kinematics::{manipulability, tool_position};
use wmra_model::{Model, ModelParams, Range, NDOF, THETA1, THETA2, THETA3, Y_B};

#[test]
fn joint_limit_error_names_joint_and_bound() {
    let m = Model::default();
    // theta2 = -20 deg (below 0) with everything else fine.
    let q = Vector4::new(deg(30.0), deg(-20.0), deg(60.0), 0.1);
    let p = tool_position(&m, &q);
    let err = solve_at(&m, &p, 0.1, true).expect_err("theta2 below its limit");
    match err {
        IkError::JointLimit {
            joint,
            value,
            min,
            max,
        } => {
            assert_eq!(joint, "theta2");
            assert_abs_diff_eq!(value, deg(-20.0), epsilon = 1e-12);
            assert_eq!((min, max), (0.0, FRAC_PI_2));
        }
        ref other => panic!("{other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("theta2 = -0.349066 rad (-20.000 deg)"),
        "{msg}"
    );
    assert!(
        msg.contains("[0.000000, 1.570796] rad ([0.000, 90.000] deg)"),
        "{msg}"
    );
    assert!(msg.contains("by 0.349066 rad (20.000 deg)"), "{msg}");
}

#[test]
fn joint_limit_reports_the_branch_that_misses_least() {
    let m = Model::default();
    // theta3 = 125 deg: the paper's branch misses theta3's 120 deg by 5 deg; the elbow-down
    // branch misses by far more. The report is the 5 deg one.
    let q = Vector4::new(deg(20.0), deg(30.0), deg(125.0), 0.0);
    let p = tool_position(&m, &q);
    match solve_at(&m, &p, 0.0, true) {
        Err(IkError::JointLimit {
            joint, value, max, ..
        }) => {
            assert_eq!(joint, "theta3");
            assert_abs_diff_eq!(value, deg(125.0), epsilon = 1e-9);
            assert_abs_diff_eq!(max, deg(120.0), epsilon = 1e-15);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn out_of_reach_says_by_how_much() {
    let m = Model::default();
    // 0.5 m straight ahead of the shoulder: 0.19 m beyond a2 + a3 = 0.31 m.
    let p = Vector3::new(0.5, 0.0, 0.10);
    let err = solve_at(&m, &p, 0.0, false).expect_err("too far");
    match err {
        IkError::OutOfReach {
            distance,
            min,
            max,
            by,
        } => {
            assert_abs_diff_eq!(distance, 0.5, epsilon = 1e-15);
            assert_abs_diff_eq!(min, 0.01, epsilon = 1e-15);
            assert_abs_diff_eq!(max, 0.31, epsilon = 1e-15);
            assert_abs_diff_eq!(by, 0.19, epsilon = 1e-15);
        }
        ref other => panic!("{other:?}"),
    }
    assert!(
        err.to_string().contains("by 0.190000 m (190.000 mm)"),
        "{err}"
    );
    // Inside the inner radius |a2 - a3| = 1 cm.
    let near = Vector3::new(0.004, 0.0, 0.10);
    match solve_at(&m, &near, 0.0, false) {
        Err(IkError::OutOfReach { by, .. }) => assert_abs_diff_eq!(by, 0.006, epsilon = 1e-15),
        other => panic!("{other:?}"),
    }
    assert_eq!(branches(&m, &near, 0.0), [None; 4]);
    // Along the whole track: the miss at the closest track position (y_b = Y clamped).
    let p = Vector3::new(0.5, 0.2, 0.10);
    match solve(
        &m,
        &p,
        &IkOptions {
            limits: true,
            track: TrackPolicy::Manipulability,
        },
    ) {
        Err(IkError::OutOfReach { by, .. }) => assert_abs_diff_eq!(by, 0.19, epsilon = 1e-12),
        other => panic!("{other:?}"),
    }
}

#[test]
fn track_and_non_finite_errors() {
    let m = Model::default();
    let p = Vector3::new(0.2, 0.1, 0.2);
    let fixed = IkOptions {
        limits: true,
        track: TrackPolicy::Fixed(0.6),
    };
    let err = solve(&m, &p, &fixed).expect_err("outside the track");
    assert_eq!(
        err,
        IkError::Track {
            value: 0.6,
            min: 0.0,
            max: 0.54
        }
    );
    assert!(err
        .to_string()
        .contains("y_b = 0.600000 m (600.0 mm) is outside the track [0.000000, 0.540000] m"));
    // With the limits off the track bound is ignored too.
    let free = IkOptions {
        limits: false,
        track: TrackPolicy::Fixed(0.6),
    };
    let q = solve(&m, &Vector3::new(0.2, 0.6, 0.2), &free).expect("limits off");
    assert_eq!(q[Y_B], 0.6);
    let nan = Vector3::new(0.2, f64::NAN, 0.2);
    assert_eq!(
        solve(&m, &nan, &IkOptions::default()),
        Err(IkError::NonFinite { field: "target.y" })
    );
    assert_eq!(
        solve_at(&m, &p, f64::INFINITY, true),
        Err(IkError::NonFinite { field: "y_b" })
    );
    let bad_current = IkOptions {
        limits: true,
        track: TrackPolicy::Nearest(f64::NAN),
    };
    assert_eq!(
        solve(&m, &p, &bad_current),
        Err(IkError::NonFinite { field: "y_b" })
    );
}

#[test]
fn nearest_keeps_the_current_track_position() {
    let m = Model::default();
    let q = Vector4::new(deg(60.0), deg(30.0), deg(70.0), 0.3);
    let p = tool_position(&m, &q);
    let sol = solve(
        &m,
        &p,
        &IkOptions {
            limits: true,
            track: TrackPolicy::Nearest(0.3),
        },
    )
    .expect("reachable at 0.3");
    assert_eq!(sol[Y_B], 0.3);
    assert_abs_diff_eq!(sol, q, epsilon = 1e-12);
}

#[test]
fn solutions_at_a_limit_are_snapped_inside() {
    let m = Model::default();
    // A pose exactly on three limits: rounding in the closed form must not reject it.
    let q = Vector4::new(0.0, 0.0, deg(10.0), 0.0);
    let p = tool_position(&m, &q);
    let sol = solve_at(&m, &p, 0.0, true).expect("on the limits");
    for i in 0..NDOF {
        assert!(m.limits().position[i].contains(sol[i], 0.0));
    }
    assert!(dist(&tool_position(&m, &sol), &p) < 1e-12);
    let q = Vector4::new(PI, FRAC_PI_2, deg(120.0), 0.54);
    let p = tool_position(&m, &q);
    let sol = solve_at(&m, &p, 0.54, true).expect("on the upper limits");
    assert!(dist(&tool_position(&m, &sol), &p) < 1e-12);
}

#[test]
fn limits_are_checked_modulo_a_turn() {
    // theta1 limited to [90, 270] deg: a target behind the chair on the -y side has
    // atan2 = -135 deg, which is 225 deg inside the range; the result is that representative.
    let mut params = ModelParams::default();
    params.limits.position[THETA1] = Range::new(deg(90.0), deg(270.0));
    let m = Model::new(params).expect("valid");
    let q = Vector4::new(deg(225.0), deg(20.0), deg(50.0), 0.2);
    let p = tool_position(&m, &q);
    let sol = solve_at(&m, &p, 0.2, true).expect("inside modulo 2 pi");
    assert_abs_diff_eq!(sol[THETA1], deg(225.0), epsilon = 1e-12);
    assert!(m.limits().position[THETA1].contains(sol[THETA1], 0.0));
    assert!(dist(&tool_position(&m, &sol), &p) < 1e-12);
    // branches() itself stays in (-pi, pi].
    let b0 = branches(&m, &p, 0.2)[0].expect("reachable");
    assert_abs_diff_eq!(b0[THETA1], deg(-135.0), epsilon = 1e-12);
    // Out by 10 deg across the wrap: reported against the nearer bound.
    let q = Vector4::new(deg(-80.0), deg(20.0), deg(50.0), 0.2);
    match solve_at(&m, &tool_position(&m, &q), 0.2, true) {
        Err(IkError::JointLimit { joint, value, .. }) => {
            assert_eq!(joint, "theta1");
            assert_abs_diff_eq!(value, deg(280.0), epsilon = 1e-9);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn several_branches_in_limits_pick_the_largest_margin() {
    // Wide limits: all four branches are in; the choice is the largest margin, stable.
    let mut params = ModelParams::default();
    params.limits.position[THETA1] = Range::new(-PI, PI);
    params.limits.position[THETA2] = Range::new(-PI, PI);
    params.limits.position[THETA3] = Range::new(-PI, PI);
    let m = Model::new(params).expect("valid");
    let p = Vector3::new(0.1, 0.15, 0.25);
    let all = branches(&m, &p, 0.0);
    let margin = |q: &Vector4<f64>| {
        (0..3)
            .map(|j| PI - q[j].abs())
            .fold(f64::INFINITY, f64::min)
    };
    let best = all
        .iter()
        .flatten()
        .copied()
        .fold(None::<Vector4<f64>>, |b, q| match b {
            Some(b) if margin(&b) >= margin(&q) => Some(b),
            _ => Some(q),
        });
    let sol = solve_at(&m, &p, 0.0, true).expect("in limits");
    assert_eq!(Some(sol), best);
    assert_eq!(solve_at(&m, &p, 0.0, true), solve_at(&m, &p, 0.0, true));
}

#[test]
fn on_the_shoulder_axis_theta1_is_free() {
    let m = Model::default();
    // Straight above the shoulder: X = Y - y_b = 0.
    let p = Vector3::new(0.0, 0.2, 0.35);
    let q = solve_at(&m, &p, 0.2, true).expect("reachable straight up");
    assert_eq!(q[THETA1], 0.0);
    assert!(dist(&tool_position(&m, &q), &p) < 1e-12);
}

#[test]
fn manipulability_policy_finds_the_interior_optimum() {
    let m = Model::default();
    // Low and close to the chair: the optimum y_b is interior (a stationary point).
    let p = Vector3::new(0.12, 0.3, 0.05);
    let q = solve(
        &m,
        &p,
        &IkOptions {
            limits: false,
            track: TrackPolicy::Manipulability,
        },
    )
    .expect("reachable");
    let mu = manipulability(&m, &q);
    // Interior: well inside the reachable interval (about 0.019 .. 0.581 m), not at an end.
    let free = feasible_track(&m, &p, false).expect("finite");
    assert_eq!(free.len(), 1);
    assert!(
        q[Y_B] > free[0].min + 0.01 && q[Y_B] < free[0].max - 0.01,
        "{q} in {free:?}"
    );
    for dy in [-1e-4, 1e-4] {
        if let Ok(qq) = solve_at(&m, &p, q[Y_B] + dy, false) {
            assert!(manipulability(&m, &qq) <= mu);
        }
    }
    assert!(dist(&tool_position(&m, &q), &p) < 1e-12);
}

#[test]
fn normalize_angle_range() {
    assert_eq!(normalize_angle(-PI), PI);
    assert_eq!(normalize_angle(PI), PI);
    assert_eq!(normalize_angle(-0.0).to_bits(), 0.0f64.to_bits());
    assert_abs_diff_eq!(normalize_angle(3.0 * PI + 0.1), -PI + 0.1, epsilon = 1e-14);
    assert_abs_diff_eq!(normalize_angle(-7.0), -7.0 + TAU, epsilon = 1e-15);
}

#[test]
fn fit_to_limits_checks_everything() {
    let m = Model::default();
    assert!(fit_to_limits(&m, &Vector4::new(0.5, 0.5, 0.5, 0.2)).is_some());
    assert!(fit_to_limits(&m, &Vector4::new(0.5, 0.5, 0.5, 0.6)).is_none());
    assert!(fit_to_limits(&m, &Vector4::new(-0.5, 0.5, 0.5, 0.2)).is_none());
    let wrapped = fit_to_limits(&m, &Vector4::new(0.5 + TAU, 0.5, 0.5, 0.2)).expect("mod 2 pi");
    assert_abs_diff_eq!(wrapped[THETA1], 0.5, epsilon = 1e-15);
}
