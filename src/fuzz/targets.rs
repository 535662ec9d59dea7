//! The fuzz targets: every message decoder and validator of `wmra-proto` (each followed by
//! what its receiver does with an accepted message — the plant's goal and torque checks, the
//! planner's planning, the dynamics controller, trajectory sampling), the `wmra model` line
//! parser and every TOML loader (each service's params, model files, sweep files). Each
//! target has valid seeds and a check that returns true when the input was accepted.

use wmra_bus::ServiceParams;
use wmra_model::chain::Chain;
use wmra_model::trajectory::{Trajectory, ViaKind};
use wmra_model::{Model, Vector5};
use wmra_proto::check::to_vec3;
use wmra_proto::topics::Topics;
use wmra_proto::{v1, valid};

/// What kind of input a target reads (chooses the structure-aware mutator).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A protobuf payload.
    Proto,
    /// A TOML file.
    Toml,
    /// One JSON line.
    Json,
}

/// A target's input check: feed one input, true when it was accepted.
pub type Check = Box<dyn FnMut(&[u8]) -> bool + Send>;

/// One fuzz target.
pub struct Target {
    /// Its name (`--target`).
    pub name: &'static str,
    /// Input kind.
    pub kind: Kind,
    /// Valid inputs to mutate.
    pub seeds: Vec<Vec<u8>>,
    /// Feed one input; true when it was accepted.
    pub check: Check,
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Target")
            .field("name", &self.name)
            .field("kind", &self.kind)
            .field("seeds", &self.seeds.len())
            .finish()
    }
}

/// Epoch of the seeds (the plant and controller under test run in it).
const EPOCH: u64 = 77;
/// Recreate a stateful receiver after this many accepted inputs (bounded memory).
const FRESH_EVERY: u64 = 4096;

fn header(source: &str) -> Option<v1::Header> {
    Some(wmra_proto::header_in(source, EPOCH))
}

fn goal_seed() -> v1::Goal {
    v1::Goal {
        header: header("cli/fuzz"),
        id: 3,
        target: Some(to_vec3([0.20, 0.30, 0.25])),
        duration: Some(1.5),
        planner: "default".into(),
        options: Some(v1::GoalOptions {
            ignore_limits: false,
            track_policy: v1::TrackPolicy::Fixed as i32,
            track_position: Some(0.2),
            path: v1::PathKind::Quintic as i32,
            rail_position: None,
        }),
        start_time: Some(0.01),
        via: vec![to_vec3([0.18, 0.10, 0.28])],
    }
}

fn trajectory_seed() -> v1::Trajectory {
    let pts = [
        Vector5::new(0.1, 0.2, 0.5, 0.0, 0.0),
        Vector5::new(0.6, 0.4, 0.9, 0.1, 0.0),
        Vector5::new(1.2, 0.3, 1.4, 0.3, 0.0),
    ];
    let tr = Trajectory::via_points(0.25, &pts, &[0.7, 1.1], ViaKind::Quintic)
        .unwrap_or_else(|_| Trajectory { segments: vec![] });
    wmra_wire::codec::trajectory_to_proto(&tr, &pts[2], 4)
}

fn state_seed(step: u64) -> v1::JointState {
    v1::JointState {
        header: header("plant/main"),
        step,
        t: step as f64 * 1e-3,
        q: vec![0.1, 0.2, 0.3, 0.2],
        qd: vec![0.01, -0.02, 0.0, 0.001],
        tool: Some(to_vec3([0.2, 0.2, 0.3])),
        admitted_goals: vec![v1::AdmittedGoal {
            goal_id: 3,
            planner: "default".into(),
            step,
        }],
        applied_tau: vec![0.1, 0.2, 0.3, 0.4],
        latest_goal: Some(v1::AdmittedGoal {
            goal_id: 3,
            planner: "default".into(),
            step,
        }),
    }
}

fn rejection() -> v1::Rejection {
    v1::Rejection {
        code: "out_of_reach".into(),
        reason: "far".into(),
    }
}

fn enc<T: prost::Message>(m: &T) -> Vec<u8> {
    wmra_proto::encode(m)
}

fn proto_targets(model: &Chain, topics: &Topics) -> Vec<Target> {
    let mut out = Vec::new();
    let dof = model.dof();

    // Goal: the plant's checks and admission (each accepted goal on a fresh clock, so that
    // the seed's id is never refused as already used).
    let plant_params = wmra_plant::Params::default();
    let (m, p) = (model.clone(), plant_params.clone());
    let mut no_via = goal_seed();
    no_via.via.clear();
    no_via.options = None;
    out.push(Target {
        name: "goal",
        kind: Kind::Proto,
        seeds: vec![enc(&goal_seed()), enc(&no_via)],
        check: Box::new(move |b| {
            let Ok(g) = wmra_proto::decode::<v1::Goal>(b) else {
                return false;
            };
            if valid::goal(&g).is_err() {
                return false;
            }
            let mut clock = wmra_plant::Clock::new(m.clone(), p.clone(), EPOCH);
            clock.check_goal(&g).is_ok() && clock.admit(&g).is_ok()
        }),
    });

    // Admission: the planner plans it.
    let (m, pp) = (model.clone(), wmra_planner::Params::default());
    let adm = v1::Admission {
        header: header("plant/main"),
        step: 10,
        t: 0.01,
        q: vec![0.1, 0.2, 0.3, 0.2],
        qd: vec![0.0; 4],
        goal: Some(no_via.clone()),
    };
    let mut with_via = adm.clone();
    with_via.goal = Some(goal_seed());
    out.push(Target {
        name: "admission",
        kind: Kind::Proto,
        seeds: vec![enc(&adm), enc(&with_via)],
        check: Box::new(move |b| {
            let Ok(a) = wmra_proto::decode::<v1::Admission>(b) else {
                return false;
            };
            let Ok(v) = valid::admission(&a, dof) else {
                return false;
            };
            let start = wmra_planner::Start {
                t: v.t,
                q: v.q,
                qd: v.qd,
            };
            wmra_planner::plan(&m, &pp, &v.goal, &start).is_ok()
        }),
    });

    // PlanResult (and the trajectory codec): the dynamics samples the trajectory.
    let plan = v1::PlanResult {
        header: header("planner/default"),
        goal_id: 3,
        step: 10,
        outcome: Some(v1::plan_result::Outcome::Trajectory(trajectory_seed())),
        info: Some(v1::PlanInfo {
            timing: "velocity".into(),
            peak_effort_ratio: vec![0.1, 0.2, 0.3, 0.4],
        }),
    };
    let mut rejected = plan.clone();
    rejected.outcome = Some(v1::plan_result::Outcome::Rejected(rejection()));
    out.push(Target {
        name: "plan_result",
        kind: Kind::Proto,
        seeds: vec![enc(&plan), enc(&rejected)],
        check: Box::new(move |b| {
            let Ok(r) = wmra_proto::decode::<v1::PlanResult>(b) else {
                return false;
            };
            match wmra_wire::plan_result(&r, dof) {
                Ok(v) => {
                    if let wmra_wire::PlanOutcome::Accepted { trajectory, .. } = v.outcome {
                        sample_through(&trajectory);
                    }
                    true
                }
                Err(_) => false,
            }
        }),
    });
    out.push(Target {
        name: "trajectory",
        kind: Kind::Proto,
        seeds: vec![enc(&trajectory_seed())],
        check: Box::new(move |b| {
            let Ok(t) = <v1::Trajectory as prost::Message>::decode(b) else {
                return false;
            };
            match wmra_wire::codec::trajectory_from_proto(&t, dof) {
                Ok(tr) => {
                    sample_through(&tr);
                    true
                }
                Err(_) => false,
            }
        }),
    });

    // JointState: the dynamics controller answers it.
    let dyn_cfg = || wmra_dynamics::Config {
        topics: topics.clone(),
        instance: "main".into(),
        model: model.clone(),
        params: wmra_dynamics::Params::default(),
    };
    let cfg = dyn_cfg();
    let mut ctl = wmra_dynamics::Controller::new(cfg.clone());
    let mut accepted = 0u64;
    let mut plain = state_seed(5);
    plain.admitted_goals.clear();
    plain.latest_goal = None;
    out.push(Target {
        name: "joint_state",
        kind: Kind::Proto,
        seeds: vec![enc(&state_seed(5)), enc(&plain)],
        check: Box::new(move |b| {
            let Ok(s) = wmra_proto::decode::<v1::JointState>(b) else {
                return false;
            };
            if valid::joint_state(&s, dof).is_err() {
                return false;
            }
            accepted += 1;
            if accepted.is_multiple_of(FRESH_EVERY) {
                ctl = wmra_dynamics::Controller::new(cfg.clone());
            }
            let _ = ctl.on_state(&s);
            true
        }),
    });

    // TorqueCommand: the plant's torque check at its current step.
    let (m, p) = (model.clone(), plant_params);
    let mut clock = wmra_plant::Clock::new(m, p, EPOCH);
    let torque = v1::TorqueCommand {
        header: header("dynamics/main"),
        step: 0,
        tau: vec![0.1, 0.2, 0.3, 0.4],
        feedforward: vec![0.1, 0.2, 0.3, 0.4],
        feedback: vec![0.0; 4],
        q_ref: vec![0.1, 0.2, 0.3, 0.2],
        qd_ref: vec![0.0; 4],
        goal_id: 3,
        reference_end_t: Some(1.5),
        latest_goal_id: 3,
        latest_goal_rejected: Some(rejection()),
        reference_done: true,
    };
    out.push(Target {
        name: "torque_command",
        kind: Kind::Proto,
        seeds: vec![enc(&torque)],
        check: Box::new(move |b| {
            let Ok(c) = wmra_proto::decode::<v1::TorqueCommand>(b) else {
                return false;
            };
            let ok = valid::torque_command(&c, dof).is_ok();
            let _ = clock.check_torque(&c);
            ok
        }),
    });

    // Messages without a validator of their own: decoded and their enums read.
    let event = v1::Event {
        header: header("plant/main"),
        severity: v1::Severity::Warn as i32,
        source: "plant".into(),
        code: "goal_refused".into(),
        message: "goal refused: Goal.id is 0".into(),
        step: Some(4),
        t: Some(0.004),
        goal_id: 9,
    };
    out.push(Target {
        name: "event",
        kind: Kind::Proto,
        seeds: vec![enc(&event)],
        check: Box::new(|b| match wmra_proto::decode::<v1::Event>(b) {
            Ok(e) => v1::Severity::try_from(e.severity).is_ok(),
            Err(_) => false,
        }),
    });
    let status = v1::ClockStatus {
        header: header("plant/main"),
        mode: v1::ClockMode::Lockstep as i32,
        phase: v1::ClockPhase::Finished as i32,
        step: 2036,
        t: 2.036,
        reason: "at rest".into(),
        missed_deadlines: 1,
        success: true,
        final_tau: vec![0.011, -1.52, 0.33, 9.81],
    };
    out.push(Target {
        name: "clock_status",
        kind: Kind::Proto,
        seeds: vec![enc(&status)],
        check: Box::new(|b| match wmra_proto::decode::<v1::ClockStatus>(b) {
            Ok(c) => {
                v1::ClockPhase::try_from(c.phase).is_ok() && v1::ClockMode::try_from(c.mode).is_ok()
            }
            Err(_) => false,
        }),
    });
    let control = v1::ClockControl {
        header: header("cli/fuzz"),
        command: v1::ControlCommand::Pause as i32,
    };
    out.push(Target {
        name: "clock_control",
        kind: Kind::Proto,
        seeds: vec![enc(&control)],
        check: Box::new(|b| match wmra_proto::decode::<v1::ClockControl>(b) {
            Ok(c) => v1::ControlCommand::try_from(c.command).is_ok(),
            Err(_) => false,
        }),
    });
    let info = v1::PlannerInfo {
        header: header("planner/default"),
        name: "default".into(),
        description: "IK + joint paths".into(),
        path_kinds: vec![0, 1],
        track_policies: vec![0, 1, 2],
        via_points: true,
        fixed_duration: true,
    };
    out.push(Target {
        name: "planner_info",
        kind: Kind::Proto,
        seeds: vec![enc(&info)],
        check: Box::new(|b| wmra_proto::decode::<v1::PlannerInfo>(b).is_ok()),
    });
    out
}

/// Sample a trajectory at its ends, inside and outside, as the controller does.
fn sample_through(tr: &Trajectory) {
    if let (Some(first), Some(last)) = (tr.segments.first(), tr.segments.last()) {
        let (a, b) = (first.t0, last.t0 + last.duration);
        for t in [a - 1.0, a, 0.5 * (a + b), b, b + 1.0] {
            std::hint::black_box(tr.sample(t));
        }
    }
}

fn text(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

fn params_target<P>(name: &'static str, model: &Chain) -> Target
where
    P: ServiceParams + serde::Serialize + 'static,
{
    let seed = toml::to_string(&P::default()).unwrap_or_default();
    let m = model.clone();
    Target {
        name,
        kind: Kind::Toml,
        seeds: vec![seed.into_bytes()],
        check: Box::new(move |b| P::from_toml_str(&text(b), &m).is_ok()),
    }
}

fn text_targets(model: &Chain) -> Vec<Target> {
    let mut out = vec![
        params_target::<wmra_planner::Params>("params_planner", model),
        params_target::<wmra_dynamics::Params>("params_dynamics", model),
        params_target::<wmra_plant::Params>("params_plant", model),
        params_target::<wmra_bridge::Params>("params_bridge", model),
    ];
    out.push(Target {
        name: "model_file",
        kind: Kind::Toml,
        seeds: vec![
            model.model().to_toml().into_bytes(),
            include_bytes!("../../examples/models/around-chair-rail.toml").to_vec(),
        ],
        check: Box::new(|b| Chain::from_toml_str(&text(b)).is_ok()),
    });
    // Model paths in a sweep file resolve against a folder with nothing in it.
    let dir = std::env::temp_dir().join("wmra-fuzz-empty");
    out.push(Target {
        name: "sweep_file",
        kind: Kind::Toml,
        seeds: vec![
            include_str!("../../examples/sweep.toml").as_bytes().to_vec(),
            b"[base]\ngoal = [0.2, 0.3, 0.25]\n[grid]\nduration = [1.0, 2.0]\nnatural_frequency = [20.0, 30.0]\n".to_vec(),
            b"[[run]]\ngoal = [0.2, 0.3, 0.25]\nvia = [[0.18, 0.10, 0.28]]\ntrack_policy = \"fixed\"\ntrack_position = 0.2\n[[run]]\ngoal = [0.1, 0.2, 0.3]\nkp = [100.0, 100.0, 100.0, 100.0]\nkd = [20.0, 20.0, 20.0, 20.0]\n".to_vec(),
        ],
        check: Box::new(move |b| crate::sweep::spec::Sweep::from_toml_str(&text(b), &dir).is_ok()),
    });
    let m = model.clone();
    out.push(Target {
        name: "model_line",
        kind: Kind::Json,
        seeds: [
            r#"{"op":"fk","q":[0.1,0.2,0.3,0.1]}"#,
            r#"{"op":"ik","position":[0.2,0.3,0.25],"limits":true,"track":0.2}"#,
            r#"{"op":"ik","position":[0.2,0.3,0.25]}"#,
            r#"{"op":"inverse_dynamics","q":[0.1,0.2,0.3,0.1],"qd":[0.1,0,0,0],"qdd":[1,2,3,4]}"#,
            r#"{"op":"forward_dynamics","q":[0.1,0.2,0.3,0.1],"qd":[0,0,0,0],"tau":[0.1,0.2,0.3,0.4]}"#,
        ]
        .iter()
        .map(|s| s.as_bytes().to_vec())
        .collect(),
        check: Box::new(move |b| {
            crate::model_cmd::answer(&m, &text(b))
                .get("error")
                .is_none()
        }),
    });
    out
}

/// Every target, in a fixed order.
pub fn all(model: &Model) -> anyhow::Result<Vec<Target>> {
    let topics = Topics::new("fuzz")?;
    let chain = Chain::straight(model.clone());
    let mut v = proto_targets(&chain, &topics);
    v.extend(text_targets(&chain));
    Ok(v)
}
