//! The pure planning function: IK with each track policy, timing within the velocity limits,
//! cubic / quintic / via points, preemption from a moving state, rejections.

use approx::assert_relative_eq;
use wmra_model::chain::ik::{self, ChainPolicy};
use wmra_model::chain::Chain;
use wmra_model::trajectory::Trajectory;
use wmra_model::{Vector3, Vector5, NDOF, Y_B};
use wmra_planner::plan::*;
use wmra_planner::Params;
use wmra_proto::check::to_vec3;
use wmra_proto::v1;

fn goal(target: [f64; 3]) -> v1::Goal {
    wmra_testkit::goal("test", 1, target)
}

fn home() -> Vector5<f64> {
    Vector5::new(1.0, 0.6, 1.2, 0.2, 0.0)
}

fn reachable_from(m: &Chain, q: Vector5<f64>) -> [f64; 3] {
    let p = m.tool_position(&q);
    [p.x, p.y, p.z]
}

#[test]
fn rest_to_rest_is_the_papers_cubic() {
    let m = Chain::default();
    let q0 = home();
    let qf_expected = Vector5::new(1.3, 0.4, 1.0, 0.2, 0.0);
    let mut g = goal(reachable_from(&m, qf_expected));
    g.duration = Some(2.0);
    let start = Start::at_rest(0.5, q0);
    let p = plan(&m, &Params::default(), &g, &start).expect("plans");
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    // NEAREST keeps y_b = 0.2 since the target is reachable there.
    for j in 0..NDOF {
        assert_relative_eq!(p.target_q[j], qf_expected[j], epsilon = 1e-9);
    }
    assert_eq!(p.trajectory.segments.len(), 1);
    let seg = &p.trajectory.segments[0];
    assert_eq!(seg.t0, 0.5);
    assert_eq!(seg.duration, 2.0);
    let tf: f64 = 2.0;
    for j in 0..NDOF {
        let d = p.target_q[j] - q0[j];
        let c = seg.joints[j].coeffs;
        // eq. 23-26
        assert_eq!(c[0], q0[j], "b0");
        assert_eq!(c[1], 0.0, "b1");
        assert_relative_eq!(c[2], 3.0 / (tf * tf) * d, epsilon = 1e-15);
        assert_relative_eq!(c[3], -2.0 / (tf * tf * tf) * d, epsilon = 1e-15);
        assert_eq!(c[4], 0.0);
        assert_eq!(c[5], 0.0);
    }
    // The tool ends at the target.
    let end = m.tool_position(&p.trajectory.sample(2.5).q);
    let target = reachable_from(&m, qf_expected);
    for i in 0..3 {
        assert_relative_eq!(end[i], target[i], epsilon = 1e-9);
    }
}

#[test]
fn papers_example_pos1_to_pos2_without_limits() {
    // Section III.B: Pos1 = [31 0 10] cm (arm straight out at y_b = 0) to
    // Pos2 = [25.1 64.5 17.5] cm with the base at y_b = 54 cm, Table 2's limits left aside.
    let m = Chain::default();
    let pos1 = Vector3::new(0.31, 0.0, 0.10);
    let q1 = ik::solve(&m, &pos1, &ChainPolicy::Fixed { s: 0.0, z_b: 0.0 }, false)
        .expect("Pos1 reachable");
    let mut g = goal([0.251, 0.645, 0.175]);
    g.duration = Some(5.0);
    g.options = Some(v1::GoalOptions {
        ignore_limits: true,
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(0.54),
        ..Default::default()
    });
    let p = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, q1)).expect("plans");
    assert_eq!(p.target_q[Y_B], 0.54);
    let end = m.tool_position(&p.trajectory.sample(5.0).q);
    assert_relative_eq!(end, Vector3::new(0.251, 0.645, 0.175), epsilon = 1e-9);
    let c = p.trajectory.segments[0].joints[Y_B].coeffs;
    assert_relative_eq!(c[2], 3.0 / 25.0 * 0.54, epsilon = 1e-15);
    assert_relative_eq!(c[3], -2.0 / 125.0 * 0.54, epsilon = 1e-15);
}

#[test]
fn automatic_duration_respects_the_velocity_limits_with_the_safety_factor() {
    let m = Chain::default();
    let qf = Vector5::new(2.5, 0.3, 0.5, 0.2, 0.0);
    let g = goal(reachable_from(&m, qf));
    let params = Params::default();
    let p = plan(&m, &params, &g, &Start::at_rest(0.0, home())).expect("plans");
    let vmax = m.velocity_limits();
    let d = p.trajectory.duration();
    let shortest = (0..NDOF)
        .map(|j| 1.5 * (p.target_q[j] - home()[j]).abs() / vmax[j])
        .fold(0.0, f64::max);
    assert_relative_eq!(d, params.duration_safety * shortest, epsilon = 1e-12);
    let peak = peak_speed(&p.trajectory);
    for j in 0..NDOF {
        assert!(peak[j] <= vmax[j] / params.duration_safety + 1e-9, "{j}");
    }
}

#[test]
fn preemption_from_a_moving_state_is_velocity_continuous() {
    let m = Chain::default();
    let g = goal(reachable_from(&m, Vector5::new(0.8, 0.9, 0.7, 0.3, 0.0)));
    let qd = Vector5::new(0.4, -0.3, 0.2, 0.05, 0.0);
    let start = Start {
        t: 1.25,
        q: home(),
        qd,
    };
    for path in [v1::PathKind::Cubic, v1::PathKind::Quintic] {
        let mut g = g.clone();
        g.options = Some(v1::GoalOptions {
            path: path as i32,
            ..Default::default()
        });
        let p = plan(&m, &Params::default(), &g, &start).expect("plans");
        let s = p.trajectory.sample(1.25);
        for j in 0..NDOF {
            assert_relative_eq!(s.q[j], home()[j], epsilon = 1e-15);
            assert_relative_eq!(s.qd[j], qd[j], epsilon = 1e-15);
        }
        let end = p.trajectory.end_time();
        let e = p.trajectory.segments[0].sample_local(end - 1.25);
        for j in 0..NDOF {
            assert_relative_eq!(e.q[j], p.target_q[j], epsilon = 1e-12);
            assert!(e.qd[j].abs() < 1e-12, "{path:?} {j}: {}", e.qd[j]);
        }
        if path == v1::PathKind::Quintic {
            assert!(e.qdd.iter().all(|a| a.abs() < 1e-9), "{:?}", e.qdd);
        }
        for j in 0..NDOF {
            assert!(peak_speed(&p.trajectory)[j] <= m.velocity_limits()[j] + 1e-9);
        }
    }
}

#[test]
fn via_points_are_passed_in_order() {
    let m = Chain::default();
    let via = [
        Vector5::new(1.2, 0.5, 1.0, 0.2, 0.0),
        Vector5::new(1.5, 0.7, 0.8, 0.2, 0.0),
    ];
    let qf = Vector5::new(1.8, 0.6, 0.6, 0.2, 0.0);
    let mut g = goal(reachable_from(&m, qf));
    g.via = via
        .iter()
        .map(|q| to_vec3(reachable_from(&m, *q)))
        .collect();
    for (path, moving) in [
        (v1::PathKind::Cubic, false),
        (v1::PathKind::Quintic, false),
        (v1::PathKind::Cubic, true),
        (v1::PathKind::Quintic, true),
    ] {
        let mut g = g.clone();
        g.options = Some(v1::GoalOptions {
            path: path as i32,
            ..Default::default()
        });
        let qd = if moving {
            Vector5::new(0.2, 0.1, -0.1, 0.0, 0.0)
        } else {
            Vector5::zeros()
        };
        let start = Start {
            t: 0.0,
            q: home(),
            qd,
        };
        let p = plan(&m, &Params::default(), &g, &start).expect("plans");
        let tr = &p.trajectory;
        assert_eq!(tr.segments.len(), 3);
        for (k, q) in via.iter().enumerate() {
            let t = tr.segments[k + 1].t0;
            let a = tr.segments[k].sample_local(tr.segments[k].duration);
            let b = tr.segments[k + 1].sample_local(0.0);
            for j in 0..NDOF {
                assert_relative_eq!(tr.sample(t).q[j], q[j], epsilon = 1e-9);
                assert_relative_eq!(a.qd[j], b.qd[j], epsilon = 1e-9);
            }
        }
        assert_relative_eq!(tr.sample(0.0).qd[0], qd[0], epsilon = 1e-15);
        let peak = peak_speed(tr);
        for (j, (p, v)) in peak.iter().zip(m.velocity_limits()).enumerate() {
            assert!(*p <= v + 1e-9, "{path:?} {j}");
        }
    }
}

#[test]
fn fixed_duration_too_short_is_accepted_with_a_warning() {
    let m = Chain::default();
    let mut g = goal(reachable_from(&m, Vector5::new(2.5, 0.3, 0.5, 0.2, 0.0)));
    g.duration = Some(0.05);
    let p = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect("plans");
    assert_eq!(p.trajectory.duration(), 0.05);
    let w = p
        .warnings
        .iter()
        .find(|w| w.code == warnings::SPEED_LIMIT)
        .expect("warned");
    assert!(w.message.contains("theta1"), "{}", w.message);
    assert!(w.message.contains("0.05 s"), "{}", w.message);
}

#[test]
fn unreachable_target_is_rejected_as_out_of_reach() {
    let m = Chain::default();
    let g = goal([2.0, 0.2, 0.1]);
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("far");
    assert_eq!(e.code, codes::OUT_OF_REACH);
    assert!(e.reason.starts_with("Goal.target: "), "{}", e.reason);
    assert!(e.reason.contains("annulus"), "{}", e.reason);
}

#[test]
fn out_of_limit_target_names_the_joint_and_bound() {
    let m = Chain::default();
    // Reachable only with theta2 < 0 (below the shoulder, in front): FIXED at y_b = 0.2.
    let below = reachable_from(&m, Vector5::new(1.5, -0.6, 0.3, 0.2, 0.0));
    let mut g = goal(below);
    g.options = Some(v1::GoalOptions {
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(0.2),
        ..Default::default()
    });
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("lim");
    assert_eq!(e.code, codes::JOINT_LIMIT, "{e}");
    assert!(e.reason.contains("theta"), "{}", e.reason);
    assert!(e.reason.contains("outside its limits"), "{}", e.reason);

    // The same target with the limits off is planned.
    g.options = Some(v1::GoalOptions {
        ignore_limits: true,
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(0.2),
        ..Default::default()
    });
    plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect("no limits");

    // NEAREST searches the track, finds no in-limit position.
    g.options = None;
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("lim");
    assert!(
        e.code == codes::NO_TRACK_POSITION || e.code == codes::JOINT_LIMIT,
        "{e}"
    );
}

#[test]
fn fixed_track_outside_the_track_is_rejected() {
    let m = Chain::default();
    let mut g = goal(reachable_from(&m, home()));
    g.options = Some(v1::GoalOptions {
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(0.9),
        ..Default::default()
    });
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("trk");
    assert_eq!(e.code, codes::TRACK, "{e}");
    assert!(e.reason.contains("0.54"), "{}", e.reason);
}

#[test]
fn fixed_without_track_position_is_rejected_naming_the_field() {
    let m = Chain::default();
    let mut g = goal(reachable_from(&m, home()));
    g.options = Some(v1::GoalOptions {
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: None,
        ..Default::default()
    });
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("no y");
    assert_eq!(e.code, codes::INVALID_GOAL);
    assert!(
        e.reason.contains("Goal.options.track_position"),
        "{}",
        e.reason
    );
}

#[test]
fn unreachable_via_point_names_the_via_point() {
    let m = Chain::default();
    let mut g = goal(reachable_from(&m, home()));
    g.via = vec![to_vec3([0.2, 0.2, 0.2]), to_vec3([3.0, 0.0, 0.0])];
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("via");
    assert_eq!(e.code, codes::OUT_OF_REACH);
    assert!(e.reason.starts_with("Goal.via[1]: "), "{}", e.reason);
}

#[test]
fn invalid_goal_fields_are_rejected() {
    let m = Chain::default();
    let mut g = goal([0.2, 0.2, 0.2]);
    g.target = None;
    let e = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect_err("bad");
    assert_eq!(e.code, codes::INVALID_GOAL);
    assert!(e.reason.contains("Goal.target"), "{}", e.reason);
}

#[test]
fn manipulability_policy_moves_the_track() {
    let m = Chain::default();
    let mut g = goal(reachable_from(&m, home()));
    g.options = Some(v1::GoalOptions {
        track_policy: v1::TrackPolicy::Manipulability as i32,
        ..Default::default()
    });
    let p = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect("plans");
    assert!(m.manipulability(&p.target_q) >= m.manipulability(&home()) - 1e-12);
}

#[test]
fn planning_is_deterministic() {
    let m = Chain::default();
    let mut g = goal(reachable_from(&m, Vector5::new(0.8, 0.9, 0.7, 0.3, 0.0)));
    g.via = vec![to_vec3(reachable_from(
        &m,
        Vector5::new(1.2, 0.5, 1.0, 0.1, 0.0),
    ))];
    let start = Start {
        t: 0.3,
        q: home(),
        qd: Vector5::new(0.1, 0.0, 0.0, 0.01, 0.0),
    };
    let a = plan(&m, &Params::default(), &g, &start).expect("plans");
    let b = plan(&m, &Params::default(), &g, &start).expect("plans");
    assert_eq!(a, b);
}

/// The paper's Pos2 from the home pose under Table 2's limits: the default planner keeps the
/// joint targets `joint_margin` inside the limits (the arm then never touches an end stop at
/// the target), where the planner without a margin lands exactly on theta3 = 10 deg.
#[test]
fn targets_keep_the_margin_from_the_limits_when_the_goal_allows() {
    let m = Chain::default();
    let pos2 = [0.251, 0.645, 0.175];
    let start = Start::at_rest(
        0.0,
        Vector5::new(
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
        ),
    );
    let none = Params {
        joint_margin: 0.0,
        track_margin: 0.0,
        ..Params::default()
    };
    let tight = plan(&m, &none, &goal(pos2), &start).expect("plans");
    let lim = m.position_limits();
    let gap = |q: &Vector5<f64>| {
        (0..NDOF)
            .map(|j| (q[j] - lim[j].min).min(lim[j].max - q[j]))
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        gap(&tight.target_q) < 1e-9,
        "without a margin Pos2 sits on a limit"
    );
    let p = plan(&m, &Params::default(), &goal(pos2), &start).expect("plans");
    let tool = m.tool_position(&p.target_q);
    assert!((tool - Vector3::from(pos2)).norm() < 1e-9);
    let margins = Params::default().margins();
    for j in 0..NDOF {
        let d = (p.target_q[j] - lim[j].min).min(lim[j].max - p.target_q[j]);
        assert!(
            d >= margins[j] - 1e-12,
            "coordinate {j}: {d} from its limit"
        );
    }
    assert!(
        !p.warnings.iter().any(|w| w.code == warnings::LIMIT_MARGIN),
        "{:?}",
        p.warnings
    );
    // A target that only the limit itself reaches: planned there, with a warning.
    let edge = Vector5::new(1.0, 0.5, lim[2].min, 0.2, 0.0);
    let mut g = goal(reachable_from(&m, edge));
    g.options = Some(v1::GoalOptions {
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(0.2),
        ..Default::default()
    });
    let p = plan(&m, &Params::default(), &g, &Start::at_rest(0.0, home())).expect("plans");
    assert!(
        p.warnings.iter().any(|w| w.code == warnings::LIMIT_MARGIN),
        "{:?}",
        p.warnings
    );
}

/// Torque timing: the shortest duration within the velocity limits and the effort bounds.
#[test]
fn torque_timing_is_the_shortest_within_the_effort_bounds() {
    let m = Chain::default();
    let g = goal(reachable_from(&m, Vector5::new(2.2, 0.9, 0.5, 0.35, 0.0)));
    let start = Start::at_rest(0.0, home());
    let velocity = plan(&m, &Params::default(), &g, &start).expect("plans");
    assert_eq!(velocity.timing, "velocity_limits");
    for fraction in [0.9, 0.3, 0.05] {
        let params = Params {
            timing: wmra_planner::Timing::Torque,
            effort_fraction: fraction,
            ..Params::default()
        };
        let p = plan(&m, &params, &g, &start).expect("plans");
        assert_eq!(p.timing, "torque_limits");
        let bounds = params.effort_bounds(&m);
        let ratio = wmra_planner::timing::peak_effort_ratio(&m, &p.trajectory, &bounds);
        assert!(ratio.iter().all(|r| *r <= 1.0), "{fraction}: {ratio:?}");
        // Shortest: 1 % faster breaks a bound or a velocity limit.
        let d = p.trajectory.duration();
        let faster = Trajectory::cubic(0.0, home(), p.target_q, d * 0.99).expect("cubic");
        let r = wmra_planner::timing::peak_effort_ratio(&m, &faster, &bounds);
        let v = peak_speed(&faster);
        let broken = r.iter().any(|x| *x > 1.0)
            || (0..NDOF).any(|j| v[j] > m.velocity_limits()[j] * (1.0 + 1e-9));
        assert!(
            broken,
            "{fraction}: {d} s is not the shortest ({r:?}, {v:?})"
        );
        eprintln!(
            "effort_fraction {fraction}: {d:.4} s (velocity timing {:.4} s)",
            velocity.trajectory.duration()
        );
    }
    // Bounds below gravity: no duration works, the reason names the joint.
    let params = Params {
        timing: wmra_planner::Timing::Torque,
        effort_limits: Some(vec![1e-4; NDOF]),
        ..Params::default()
    };
    let e = plan(&m, &params, &g, &start).expect_err("infeasible");
    assert_eq!(e.code, codes::EFFORT_LIMIT);
    assert!(e.reason.contains("effort bound"), "{}", e.reason);
}

/// Each via point resolves the track with the goal's policy, from the previous point's track
/// position: a via point out of reach at the current track position moves the track.
#[test]
fn via_points_resolve_the_track_per_point() {
    let m = Chain::default();
    let start = Start::at_rest(0.0, home());
    let via_q = Vector5::new(1.4, 0.5, 1.0, 0.45, 0.0);
    let via = reachable_from(&m, via_q);
    let at_home = ik::solve(
        &m,
        &Vector3::from(via),
        &ChainPolicy::Fixed {
            s: home()[Y_B],
            z_b: 0.0,
        },
        true,
    );
    assert!(at_home.is_err(), "the via point needs the track to move");
    let mut g = goal(reachable_from(&m, Vector5::new(1.2, 0.6, 1.1, 0.45, 0.0)));
    g.via = vec![to_vec3(via)];
    let p = plan(&m, &Params::default(), &g, &start).expect("plans");
    let t1 = p.trajectory.segments[1].t0;
    let at_via = p.trajectory.sample(t1).q;
    let tool = m.tool_position(&at_via);
    assert!((tool - Vector3::from(via)).norm() < 1e-9);
    assert!(
        at_via[Y_B] > home()[Y_B] + 0.1,
        "track moved to {}",
        at_via[Y_B]
    );
}

/// The paper's motion Pos1 → Pos2 (limits left aside, base to y_b = 0.54 m) without a fixed
/// duration: the default planner's duration (1.25 × the velocity-limited minimum) against the
/// torque-limited planner's (the shortest within the velocity limits and 90 % of the effort
/// limits). Printed for the record; the torque plan stays within its bounds.
#[test]
fn papers_motion_timed_by_velocity_and_by_torque() {
    let m = Chain::default();
    let q1 = ik::solve(
        &m,
        &Vector3::new(0.31, 0.0, 0.10),
        &ChainPolicy::Fixed { s: 0.0, z_b: 0.0 },
        false,
    )
    .expect("Pos1 reachable");
    let mut g = goal([0.251, 0.645, 0.175]);
    g.options = Some(v1::GoalOptions {
        ignore_limits: true,
        track_policy: v1::TrackPolicy::Fixed as i32,
        track_position: Some(0.54),
        ..Default::default()
    });
    let start = Start::at_rest(0.0, q1);
    let velocity = plan(&m, &Params::default(), &g, &start).expect("plans");
    let torque_params = Params {
        timing: wmra_planner::Timing::Torque,
        ..Params::default()
    };
    let torque = plan(&m, &torque_params, &g, &start).expect("plans");
    let (dv, dt) = (velocity.trajectory.duration(), torque.trajectory.duration());
    eprintln!(
        "Pos1 -> Pos2: velocity timing {dv:.4} s (peak effort ratios {:?}), torque timing {dt:.4} s (peak effort ratios {:?})",
        velocity.peak_effort_ratio, torque.peak_effort_ratio
    );
    assert!(
        dt <= dv,
        "the torque planner is never slower here: {dt} vs {dv}"
    );
    let bounds = torque_params.effort_bounds(&m);
    let r = wmra_planner::timing::peak_effort_ratio(&m, &torque.trajectory, &bounds);
    assert!(r.iter().all(|x| *x <= 1.0), "{r:?}");
}
