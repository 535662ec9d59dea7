//! The planner on the chain of the example models: the track round the chair (4 DOF, `s` the
//! arc length) and the same with the vertical rail (5 DOF, `z_b`). Targets in front of the
//! chair, near the floor and at the user's mouth (docs/model.md, "The chair frame").

use std::path::Path;

use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::trajectory::Trajectory;
use wmra_model::{Vector3, Vector5};
use wmra_planner::plan::*;
use wmra_planner::service::Output;
use wmra_planner::{Config, Params, Planner, Timing};
use wmra_proto::check::to_vec3;
use wmra_proto::topics::Topics;
use wmra_proto::v1;
use wmra_wire::codec::trajectory_to_proto;
use wmra_wire::PlanOutcome;

fn example(name: &str) -> Chain {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/models")
        .join(name);
    Chain::from_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn curved() -> Chain {
    example("around-chair.toml")
}

fn rail() -> Chain {
    example("around-chair-rail.toml")
}

fn goal(target: [f64; 3]) -> v1::Goal {
    wmra_testkit::goal("test", 1, target)
}

fn with_options(mut g: v1::Goal, o: v1::GoalOptions) -> v1::Goal {
    g.options = Some(o);
    g
}

/// On the right armrest, 0.2 m along it; the arm up and folded (the paper's home pose).
fn armrest() -> Vector5<f64> {
    Vector5::new(
        std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_4,
        std::f64::consts::FRAC_PI_2,
        0.2,
        0.0,
    )
}

/// In front of the chair, 0.16 m beyond the front bar (y = 0.64 m), 0.2 m above the armrests.
const FRONT: [f64; 3] = [-0.25, 0.80, 0.20];
/// Low beside the right armrest, 0.38 m above the floor (z = -0.70 m): the lowest the arm
/// reaches with the rail at its bottom is about z = -0.37 m (theta2 >= 0, theta3 >= 10 deg,
/// the arm stretched out), so the floor itself (and z = -0.55 m) is out of reach.
const FLOOR: [f64; 3] = [0.25, 0.47, -0.32];
/// The user's mouth (docs/model.md, "The chair frame").
const MOUTH: [f64; 3] = [-0.25, 0.15, 0.45];

/// The tool at the end of the plan is at `target` (1e-9 m), the target joints are the end of
/// the trajectory, and every sampled point stays within the position and velocity limits.
fn assert_reaches_within_limits(c: &Chain, p: &Plan, target: [f64; 3]) {
    assert_reaches(c, p, target);
    assert!(
        outside_limits(c, &p.trajectory).is_none(),
        "{:?}",
        outside_limits(c, &p.trajectory)
    );
    assert!(
        !p.warnings
            .iter()
            .any(|w| w.code == warnings::PATH_OUTSIDE_LIMITS || w.code == warnings::SPEED_LIMIT),
        "{:?}",
        p.warnings
    );
}

/// The tool at the end of the plan is at `target` (1e-9 m), at rest at the target joints.
fn assert_reaches(c: &Chain, p: &Plan, target: [f64; 3]) {
    let tr = &p.trajectory;
    let end = tr.sample(tr.end_time());
    let tool = c.tool_position(&end.q);
    assert!(
        (tool - Vector3::from(target)).norm() < 1e-9,
        "tool ends at {tool:?}, target {target:?}"
    );
    assert!((c.tool_position(&p.target_q) - Vector3::from(target)).norm() < 1e-9);
    for j in 0..c.dof() {
        assert!((end.q[j] - p.target_q[j]).abs() < 1e-12, "{j}");
        assert!(end.qd[j].abs() < 1e-12, "{j}: {}", end.qd[j]);
    }
    if c.dof() == 4 {
        assert_eq!(p.target_q[Z_B], 0.0);
        for seg in &tr.segments {
            assert_eq!(seg.joints[Z_B].coeffs, [0.0; 6], "slot 4 stays 0 at 4 DOF");
        }
    }
}

/// The first sample of `tr` (256 a segment) outside a position or velocity limit.
fn outside_limits(c: &Chain, tr: &Trajectory) -> Option<String> {
    let (pos, vel) = (c.position_limits(), c.velocity_limits());
    for seg in &tr.segments {
        for i in 0..=256 {
            let s = seg.sample_local(seg.duration * i as f64 / 256.0);
            for j in 0..c.dof() {
                let name = c.joint_names()[j];
                if !pos[j].contains(s.q[j], 1e-12) {
                    return Some(format!("{name} = {} outside {:?}", s.q[j], pos[j]));
                }
                if s.qd[j].abs() > vel[j] {
                    return Some(format!("{name} moves at {}", s.qd[j]));
                }
            }
        }
    }
    None
}

fn bits(tr: &Trajectory) -> Vec<u64> {
    tr.segments
        .iter()
        .flat_map(|s| {
            [s.t0.to_bits(), s.duration.to_bits()].into_iter().chain(
                s.joints
                    .iter()
                    .flat_map(|p| p.coeffs.iter().map(|c| c.to_bits())),
            )
        })
        .collect()
}

#[test]
fn a_goal_in_front_of_the_chair_from_the_right_armrest() {
    let c = curved();
    assert_eq!((c.dof(), c.is_straight()), (4, false));
    let start = Start::at_rest(0.0, armrest());
    for policy in [v1::TrackPolicy::Nearest, v1::TrackPolicy::Manipulability] {
        for path in [v1::PathKind::Cubic, v1::PathKind::Quintic] {
            let g = with_options(
                goal(FRONT),
                v1::GoalOptions {
                    track_policy: policy as i32,
                    path: path as i32,
                    ..Default::default()
                },
            );
            let p = plan(&c, &Params::default(), &g, &start).expect("plans");
            assert_reaches_within_limits(&c, &p, FRONT);
            // The carriage leaves the armrest (s <= 0.54 m) for the front of the chair.
            assert!(p.target_q[S] > 0.54, "{policy:?}: s = {}", p.target_q[S]);
            assert_eq!(p.peak_effort_ratio.len(), 4);
            assert_eq!(p.timing, "velocity_limits");
        }
    }
}

#[test]
fn the_curved_track_keeps_the_margins() {
    let c = curved();
    let p = plan(
        &c,
        &Params::default(),
        &goal(FRONT),
        &Start::at_rest(0.0, armrest()),
    )
    .expect("plans");
    let m = Params::default().margins();
    let lim = c.position_limits();
    for j in 0..4 {
        let d = (p.target_q[j] - lim[j].min).min(lim[j].max - p.target_q[j]);
        assert!(d >= m[j] - 1e-12, "{j}: {d}");
    }
    assert!(
        !p.warnings.iter().any(|w| w.code == warnings::LIMIT_MARGIN),
        "{:?}",
        p.warnings
    );
}

#[test]
fn via_points_round_the_corner_and_torque_timing_on_the_curved_track() {
    let c = curved();
    let start = Start::at_rest(0.0, armrest());
    let mut g = goal(FRONT);
    // A via point at the front-right corner, reached from s on the arc.
    let via_q = Vector5::new(1.2, 0.5, 1.0, 0.54 + 0.05 * std::f64::consts::PI, 0.0);
    let via = c.tool_position(&via_q);
    g.via = vec![to_vec3([via.x, via.y, via.z])];
    let p = plan(&c, &Params::default(), &g, &start).expect("plans");
    assert_eq!(p.trajectory.segments.len(), 2);
    let at_via = p.trajectory.sample(p.trajectory.segments[1].t0).q;
    assert!((c.tool_position(&at_via) - via).norm() < 1e-9);
    assert!(at_via[S] > 0.54, "on the arc: s = {}", at_via[S]);
    assert_reaches(&c, &p, FRONT);
    // The spline through the via point may leave a limit between the points: then it says so.
    let outside = outside_limits(&c, &p.trajectory);
    let warned = p
        .warnings
        .iter()
        .any(|w| w.code == warnings::PATH_OUTSIDE_LIMITS);
    assert_eq!(outside.is_some(), warned, "{outside:?} {:?}", p.warnings);

    let torque = Params {
        timing: Timing::Torque,
        ..Params::default()
    };
    let p = plan(&c, &torque, &goal(FRONT), &start).expect("plans");
    assert_eq!(p.timing, "torque_limits");
    let bounds = torque.effort_bounds(&c);
    let r = wmra_planner::timing::peak_effort_ratio(&c, &p.trajectory, &bounds);
    assert_eq!(r.len(), 4);
    assert!(r.iter().all(|x| *x <= 1.0), "{r:?}");
    assert_reaches_within_limits(&c, &p, FRONT);
}

#[test]
fn a_rail_position_on_a_model_without_the_rail_is_refused() {
    for c in [Chain::default(), curved()] {
        let g = with_options(
            goal(FRONT),
            v1::GoalOptions {
                track_policy: v1::TrackPolicy::Fixed as i32,
                track_position: Some(0.3),
                rail_position: Some(0.1),
                ..Default::default()
            },
        );
        let e =
            plan(&c, &Params::default(), &g, &Start::at_rest(0.0, armrest())).expect_err("no rail");
        assert_eq!(e.code, codes::INVALID_GOAL);
        assert!(e.reason.contains("Goal.options.rail_position"), "{e}");
        assert!(e.reason.contains("the model has no rail"), "{e}");
    }
    // A start with slot 4 set on a 4-DOF model is refused too.
    let mut q = armrest();
    q[Z_B] = 0.1;
    let e = plan(
        &curved(),
        &Params::default(),
        &goal(FRONT),
        &Start::at_rest(0.0, q),
    )
    .expect_err("slot 4");
    assert!(e.reason.contains("JointState.q[4]"), "{e}");
}

#[test]
fn the_rail_reaches_the_floor_and_the_mouth_with_five_polynomials() {
    let c = rail();
    assert_eq!(c.dof(), 5);
    let start = Start::at_rest(0.0, armrest());
    for target in [FLOOR, MOUTH] {
        for policy in [v1::TrackPolicy::Nearest, v1::TrackPolicy::Manipulability] {
            let g = with_options(
                goal(target),
                v1::GoalOptions {
                    track_policy: policy as i32,
                    ..Default::default()
                },
            );
            let p = plan(&c, &Params::default(), &g, &start)
                .unwrap_or_else(|e| panic!("{target:?} {policy:?}: {e}"));
            assert_reaches_within_limits(&c, &p, target);
            assert_eq!(p.peak_effort_ratio.len(), 5);
            let wire = trajectory_to_proto(&p.trajectory, &p.target_q, 5);
            assert!(wire.segments.iter().all(|s| s.joints.len() == 5));
            assert_eq!(wire.target_q.len(), 5);
            eprintln!(
                "{target:?} {policy:?}: q = {:?}, {:.3} s",
                p.target_q.as_slice(),
                p.trajectory.duration()
            );
        }
    }
    // The floor needs the rail down, the mouth the rail up.
    let floor = plan(&c, &Params::default(), &goal(FLOOR), &start).expect("plans");
    assert!(floor.target_q[Z_B] < 0.0, "{}", floor.target_q[Z_B]);
    let mouth = plan(&c, &Params::default(), &goal(MOUTH), &start).expect("plans");
    assert!(mouth.target_q[Z_B] > 0.0, "{}", mouth.target_q[Z_B]);
}

#[test]
fn the_fixed_policy_holds_the_rail_position() {
    let c = rail();
    let start = Start::at_rest(0.0, armrest());
    let fixed = |rail_position| {
        with_options(
            goal(MOUTH),
            v1::GoalOptions {
                track_policy: v1::TrackPolicy::Fixed as i32,
                track_position: Some(0.15),
                rail_position,
                ..Default::default()
            },
        )
    };
    let p = plan(&c, &Params::default(), &fixed(Some(0.2)), &start).expect("plans");
    assert_eq!((p.target_q[S], p.target_q[Z_B]), (0.15, 0.2));
    assert_reaches_within_limits(&c, &p, MOUTH);
    // Without a rail position: where the base is.
    let mut at = start;
    at.q[Z_B] = 0.2;
    let p = plan(&c, &Params::default(), &fixed(None), &at).expect("plans");
    assert_eq!((p.target_q[S], p.target_q[Z_B]), (0.15, 0.2));
    // Too high there: refused as on the straight track, naming the joint.
    let e = plan(&c, &Params::default(), &fixed(Some(0.25)), &start).expect_err("theta2");
    assert_eq!(e.code, codes::JOINT_LIMIT, "{e}");
    assert!(e.reason.contains("theta2"), "{e}");
    // A rail position alone (`wmra run --rail Z`) keeps the carriage where it is.
    let mut at = start;
    at.q[S] = 0.15;
    let alone = with_options(
        goal(MOUTH),
        v1::GoalOptions {
            track_policy: v1::TrackPolicy::Fixed as i32,
            rail_position: Some(0.2),
            ..Default::default()
        },
    );
    let p = plan(&c, &Params::default(), &alone, &at).expect("plans");
    assert_eq!((p.target_q[S], p.target_q[Z_B]), (0.15, 0.2));
    // Without either: refused, saying what to give.
    let mut neither = alone.clone();
    if let Some(o) = neither.options.as_mut() {
        o.rail_position = None;
    }
    let e = plan(&c, &Params::default(), &neither, &at).expect_err("no position");
    assert!(e.reason.contains("rail_position alone"), "{e}");
}

#[test]
fn a_rail_position_off_the_rail_is_refused_naming_the_bound() {
    let c = rail();
    let g = with_options(
        goal(MOUTH),
        v1::GoalOptions {
            track_policy: v1::TrackPolicy::Fixed as i32,
            track_position: Some(0.8),
            rail_position: Some(0.45),
            ..Default::default()
        },
    );
    let e = plan(&c, &Params::default(), &g, &Start::at_rest(0.0, armrest())).expect_err("off");
    assert_eq!(e.code, codes::RAIL, "{e}");
    assert!(e.reason.starts_with("Goal.target: "), "{e}");
    assert!(e.reason.contains("z_b = 0.450000 m"), "{e}");
    assert!(e.reason.contains("[-0.500000, 0.300000]"), "{e}");
}

#[test]
fn the_new_ik_errors_have_their_codes() {
    use wmra_model::chain::ik::ChainIkError;
    let rail = ChainIkError::Rail {
        value: 1.0,
        min: -0.5,
        max: 0.3,
    };
    assert_eq!(ik_code(&rail), codes::RAIL);
    let none = ChainIkError::NoBasePosition {
        s_min: 0.0,
        s_max: 1.0,
        z_min: -0.5,
        z_max: 0.3,
    };
    assert_eq!(ik_code(&none), codes::NO_BASE_POSITION);
    let r = Rejection::from_ik("Goal.via[2]", &none);
    assert_eq!(r.code, "no_base_position");
    assert!(
        r.reason.starts_with("Goal.via[2]: no (s, z_b)"),
        "{}",
        r.reason
    );
}

#[test]
fn five_dof_torque_timing_and_effort_limits() {
    let c = rail();
    let start = Start::at_rest(0.0, armrest());
    let params = Params {
        timing: Timing::Torque,
        effort_limits: Some(vec![5.0, 10.0, 5.0, 50.0, 40.0]),
        ..Params::default()
    };
    use wmra_bus::ServiceParams as _;
    params.validate(&c).expect("5 entries at 5 DOF");
    let p = plan(&c, &params, &goal(FLOOR), &start).expect("plans");
    assert_eq!(p.timing, "torque_limits");
    let r = wmra_planner::timing::peak_effort_ratio(&c, &p.trajectory, &params.effort_bounds(&c));
    assert_eq!(r.len(), 5);
    assert!(r.iter().all(|x| *x <= 1.0), "{r:?}");
    assert_reaches_within_limits(&c, &p, FLOOR);
    // The rail carries the arm: its actuator works against gravity.
    assert!(p.peak_effort_ratio[Z_B] > 0.0);

    let e = Params::from_toml_str("effort_limits = [5.0, 10.0, 5.0, 50.0]\n", &c)
        .expect_err("4 entries at 5 DOF");
    let text = e.to_string();
    assert_eq!(e.field(), Some("effort_limits"));
    assert!(
        text.contains("the model has 5 DOF [theta1, theta2, theta3, s, z_b]"),
        "{text}"
    );
    let e = Params::from_toml_str("effort_limits = [5.0, 10.0, 5.0, 50.0, 40.0]\n", &curved())
        .expect_err("5 entries at 4 DOF");
    assert!(
        e.to_string()
            .contains("the model has 4 DOF [theta1, theta2, theta3, s]"),
        "{e}"
    );
    Params::from_toml_str(
        "effort_limits = [5.0, 10.0, 5.0, 50.0]\n",
        &Chain::default(),
    )
    .expect("4 entries at 4 DOF");
}

#[test]
fn a_five_dof_plan_result_round_trips_bit_exactly() {
    let c = rail();
    let start = Start {
        t: 0.125,
        q: armrest(),
        qd: Vector5::new(0.1, -0.05, 0.02, 0.03, -0.04),
    };
    let mut g = goal(MOUTH);
    let via = c.tool_position(&Vector5::new(1.4, 0.5, 1.0, 0.45, 0.1));
    g.via = vec![to_vec3([via.x, via.y, via.z])];
    for path in [v1::PathKind::Cubic, v1::PathKind::Quintic] {
        let g = with_options(
            g.clone(),
            v1::GoalOptions {
                path: path as i32,
                ..Default::default()
            },
        );
        let p = plan(&c, &Params::default(), &g, &start).expect("plans");
        let result = v1::PlanResult {
            header: Some(wmra_proto::header("planner/default")),
            goal_id: 1,
            step: 125,
            outcome: Some(v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
                &p.trajectory,
                &p.target_q,
                5,
            ))),
            info: Some(v1::PlanInfo {
                timing: p.timing.to_string(),
                peak_effort_ratio: wmra_planner::timing::as_list(&p.peak_effort_ratio),
            }),
        };
        let bytes = wmra_proto::encode(&result);
        let back: v1::PlanResult = wmra_proto::decode(&bytes).expect("decodes");
        let view = wmra_wire::plan_result(&back, 5).expect("valid at 5 DOF");
        let PlanOutcome::Accepted {
            trajectory,
            target_q,
        } = view.outcome
        else {
            panic!("{:?}", view.outcome)
        };
        assert_eq!(bits(&trajectory), bits(&p.trajectory), "{path:?}");
        let tq: Vec<u64> = target_q.iter().map(|x| x.to_bits()).collect();
        let want: Vec<u64> = p.target_q.iter().map(|x| x.to_bits()).collect();
        assert_eq!(tq, want);
        // The same result read as 4 DOF is refused, naming the count.
        let e = wmra_wire::plan_result(&back, 4).expect_err("5 polynomials at 4 DOF");
        assert!(e.to_string().contains("4"), "{e}");
    }
}

#[test]
fn a_five_dof_planner_answers_five_dof_admissions() {
    let mut planner = Planner::new(Config {
        topics: Topics::new("t").expect("run"),
        instance: "default".into(),
        model: rail(),
        params: Params::default(),
    });
    let q = armrest();
    let admission = |q: Vec<f64>, qd: Vec<f64>| v1::Admission {
        header: Some(wmra_proto::header_in("plant/main", 3)),
        step: 10,
        t: 0.01,
        q,
        qd,
        goal: Some(goal(FLOOR)),
    };
    let out = planner.on_admission(&admission(q.as_slice().to_vec(), vec![0.0; 5]));
    let Some(Output::Publish(r)) = out.first() else {
        panic!("{out:?}")
    };
    let Some(v1::plan_result::Outcome::Trajectory(t)) = &r.outcome else {
        panic!("{r:?}")
    };
    assert!(t.segments.iter().all(|s| s.joints.len() == 5));
    assert_eq!(t.target_q.len(), 5);
    assert_eq!(r.info.as_ref().map(|i| i.peak_effort_ratio.len()), Some(5));
    let view = wmra_wire::plan_result(r, 5).expect("valid");
    let PlanOutcome::Accepted { target_q, .. } = view.outcome else {
        panic!()
    };
    assert!((rail().tool_position(&target_q) - Vector3::from(FLOOR)).norm() < 1e-9);

    // A 4-DOF admission is refused, naming the field and the count.
    let mut four = admission(q.as_slice()[..4].to_vec(), vec![0.0; 4]);
    four.goal.as_mut().expect("goal").id = 2;
    let out = planner.on_admission(&four);
    let Some(Output::Event(ev)) = out.first() else {
        panic!("{out:?}")
    };
    assert_eq!(ev.code, "invalid_admission");
    assert!(ev.message.contains("Admission.q"), "{}", ev.message);
    assert!(ev.message.contains("expected 5"), "{}", ev.message);
}

/// A seeded generator in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Targets from random in-limit poses of both example chains, from random in-limit starts,
/// with every policy (FIXED at the pose's own `s`, `z_b`): each is planned, ends on its target,
/// and its target joints keep the margins (or the plan says `limit_margin`).
#[test]
fn random_reachable_targets_round_the_chair_are_planned() {
    for c in [curved(), rail()] {
        let dof = c.dof();
        let lim = c.position_limits();
        let margins = Params::default().margins();
        let mut r = Lcg(2026);
        let pose = |r: &mut Lcg| {
            let mut q = Vector5::zeros();
            for j in 0..dof {
                q[j] = lim[j].min + lim[j].span() * r.next();
            }
            q
        };
        for case in 0..60 {
            let (q, q0) = (pose(&mut r), pose(&mut r));
            let p = c.tool_position(&q);
            let policy = case % 3;
            let g = with_options(
                goal([p.x, p.y, p.z]),
                v1::GoalOptions {
                    track_policy: policy,
                    track_position: Some(q[S]),
                    rail_position: (dof == 5).then_some(q[Z_B]),
                    ..Default::default()
                },
            );
            let plan = plan(&c, &Params::default(), &g, &Start::at_rest(0.0, q0))
                .unwrap_or_else(|e| panic!("{dof} DOF case {case}: {q:?}: {e}"));
            assert_reaches(&c, &plan, [p.x, p.y, p.z]);
            let kept = (0..dof).all(|j| {
                let d = (plan.target_q[j] - lim[j].min).min(lim[j].max - plan.target_q[j]);
                d >= margins[j] - 1e-9
            });
            let warned = plan
                .warnings
                .iter()
                .any(|w| w.code == warnings::LIMIT_MARGIN);
            assert!(kept || warned, "{dof} DOF case {case}: {:?}", plan.target_q);
            if policy == v1::TrackPolicy::Fixed as i32 {
                assert_eq!(plan.target_q[S], q[S]);
                assert_eq!(plan.target_q[Z_B], q[Z_B]);
            }
        }
    }
}
