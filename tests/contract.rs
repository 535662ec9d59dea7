//! The contract between the services, over real Zenoh: a planner that breaks it ends its goal
//! with the field named (never a hang); a refused or rejected goal makes `wmra goal --wait`
//! exit non-zero at once with the reason; plant runs back to back on one run id against
//! long-lived services; a restarted dynamics service resumes from the planners' history; runs
//! in a row each record every step from 0.

mod common;

use std::time::{Duration, Instant};
use wmra_testkit::{within, BOUND as T};

use common::{assert_bit_identical, read_record, scratch, Mesh};
use wmra_bus::{Liveness, Node, Pub, Sub};
use wmra_model::chain::Chain;
use wmra_model::trajectory::Trajectory;
use wmra_model::{Model, Vector4, Vector5};
use wmra_proto::topics::Topics;
use wmra_proto::v1;
use wmra_sim::embedded::{self, loopback_mesh, RunOptions, Shutdown};
use wmra_wire::codec::trajectory_to_proto;

const GOAL: [f64; 3] = [0.20, 0.30, 0.25];

fn goal(id: u64, planner: &str) -> v1::Goal {
    v1::Goal {
        duration: Some(0.5),
        planner: planner.to_string(),
        ..wmra_testkit::goal("cli/test", id, GOAL)
    }
}

/// A planner written from the .proto alone, that answers with whatever it is told to.
struct Rogue {
    node: Node,
    admissions: Sub<v1::Admission>,
    events: Sub<v1::Event>,
    clock: Sub<v1::ClockStatus>,
    plan: Pub,
    goal: Pub,
}

impl Rogue {
    async fn join(session: &zenoh::Session, topics: &Topics) -> Self {
        let b = within(
            "join",
            Node::join(session, topics.clone(), "planner", "rogue"),
        )
        .await
        .expect("join");
        let admissions = b.subscriber(topics.admission("rogue")).await.expect("sub");
        let events = b.subscriber(topics.event()).await.expect("sub");
        let clock = b.subscriber(topics.clock()).await.expect("sub");
        let node = b.announce().await.expect("announce");
        let plan = node.publisher(topics.plan("rogue")).await.expect("pub");
        let goal = node.publisher(topics.goal()).await.expect("pub");
        Self {
            node,
            admissions,
            events,
            clock,
            plan,
            goal,
        }
    }

    async fn admission(&self) -> v1::Admission {
        within("admission", self.node.recv(&self.admissions))
            .await
            .expect("open")
    }

    /// The Admission of goal `id` (skipping re-sent ones of earlier goals: the plant repeats
    /// a step's Admissions whenever it re-sends that state).
    async fn admission_of(&self, id: u64) -> v1::Admission {
        within(&format!("the Admission of goal {id}"), async {
            loop {
                let a = self.node.recv(&self.admissions).await.expect("open");
                if a.goal.as_ref().is_some_and(|g| g.id == id) {
                    return a;
                }
            }
        })
        .await
    }

    /// The next Event with `code` whose message contains `needle` (any goal).
    async fn refusal(&self, code: &str, needle: &str) -> v1::Event {
        within(&format!("a {code} Event saying {needle:?}"), async {
            loop {
                let ev = self.node.recv(&self.events).await.expect("open");
                if ev.code == code && ev.message.contains(needle) {
                    return ev;
                }
            }
        })
        .await
    }

    /// The Events during `window`.
    async fn events_during(&self, window: Duration) -> Vec<v1::Event> {
        let until = tokio::time::Instant::now() + window;
        let mut out = Vec::new();
        while let Ok(ev) = tokio::time::timeout_at(until, self.node.recv(&self.events)).await {
            out.push(ev.expect("open"));
        }
        out
    }

    /// The next Event with `code` about goal `id` (and every Event about it before that).
    async fn event(&self, code: &str, id: u64) -> (v1::Event, Vec<v1::Event>) {
        let mut before = Vec::new();
        loop {
            let ev = within(code, self.node.recv(&self.events))
                .await
                .expect("open");
            if ev.goal_id == id {
                if ev.code == code {
                    return (ev, before);
                }
                before.push(ev);
            }
        }
    }
}

/// A valid answer to `a`: a cubic to a pose near the start.
fn valid_plan(a: &v1::Admission) -> v1::PlanResult {
    let q0 = Vector5::new(a.q[0], a.q[1], a.q[2], a.q[3], 0.0);
    let qf = q0 + Vector5::new(0.05, 0.02, -0.02, 0.01, 0.0);
    let tr = Trajectory::cubic(a.t, q0, qf, 0.5).expect("cubic");
    v1::PlanResult {
        header: Some(wmra_proto::header_in(
            "planner/rogue",
            wmra_proto::epoch_of(a),
        )),
        goal_id: a.goal.as_ref().map_or(0, |g| g.id),
        step: a.step,
        outcome: Some(v1::plan_result::Outcome::Trajectory(trajectory_to_proto(
            &tr, &qf, 4,
        ))),
        info: None,
    }
}

fn coeffs(p: &mut v1::PlanResult) -> &mut v1::Trajectory {
    match &mut p.outcome {
        Some(v1::plan_result::Outcome::Trajectory(t)) => t,
        _ => panic!("not a trajectory"),
    }
}

type Task = tokio::task::JoinHandle<anyhow::Result<()>>;

fn spawn_dynamics(s: &zenoh::Session, topics: &Topics, sig: Shutdown) -> Task {
    let cfg = wmra_dynamics::Config {
        topics: topics.clone(),
        instance: "main".into(),
        model: Chain::default(),
        params: wmra_dynamics::Params::default(),
    };
    let (s, sig) = (s.clone(), sig.signal());
    tokio::spawn(async move { wmra_dynamics::run(&s, cfg, sig).await })
}

fn spawn_plant(
    s: &zenoh::Session,
    topics: &Topics,
    params: wmra_plant::Params,
    sig: &Shutdown,
) -> tokio::task::JoinHandle<anyhow::Result<wmra_plant::Outcome>> {
    let cfg = wmra_plant::Config {
        topics: topics.clone(),
        instance: "main".into(),
        model: Chain::default(),
        params,
    };
    wmra_plant::spawn(s, cfg, sig.signal())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_plan_that_breaks_the_contract_ends_its_goal_naming_the_field() {
    let run = "t-contract";
    let topics = Topics::new(run).expect("topics");
    let s = loopback_mesh(run, 3).await.expect("sessions");
    let shutdown = Shutdown::new();
    let rogue = Rogue::join(&s[2], &topics).await;
    let dynamics = spawn_dynamics(&s[1], &topics, shutdown.clone());
    let mut live = Liveness::watch(&s[2], topics.alive_any("dynamics"))
        .await
        .expect("watch");
    assert!(live.wait_any(T).await.expect("live"));

    // Run 1 ends with the goal: a 7-coefficient polynomial, FINISHED success = false.
    let plant = spawn_plant(
        &s[0],
        &topics,
        wmra_plant::Params {
            start: wmra_plant::StartParam::OnGoal,
            stop_at_rest: true,
            epoch: Some(1),
            ..Default::default()
        },
        &shutdown,
    );
    let mut live = Liveness::watch(&s[2], topics.alive_any("plant"))
        .await
        .expect("watch");
    assert!(live.wait_any(T).await.expect("live"));
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut g = goal(1, "rogue");
    g.start_time = Some(0.0);
    rogue.goal.put(&g).await.expect("put");
    let a = rogue.admission().await;
    assert_eq!((a.step, wmra_proto::epoch_of(&a)), (0, 1));
    let mut p = valid_plan(&a);
    coeffs(&mut p).segments[0].joints[1].coeffs.push(0.0);
    let sent = Instant::now();
    rogue.plan.put(&p).await.expect("put");
    let (ev, before) = rogue.event("goal_rejected", 1).await;
    let took = sent.elapsed();
    assert!(
        ev.message
            .contains("PlanResult.trajectory.segments[0].joints[1].coeffs")
            && ev.message.contains("at most 6"),
        "{}",
        ev.message
    );
    // The dynamics service said why, to the planner (its Event and the plant's come by two
    // paths: either may be first).
    let refused = match before.into_iter().find(|e| e.code == "plan_refused") {
        Some(e) => e,
        None => rogue.event("plan_refused", 1).await.0,
    };
    assert!(refused.message.contains("at most 6"), "{}", refused.message);
    assert_eq!(
        refused.header.as_ref().map(|h| h.source.as_str()),
        Some("dynamics/main")
    );
    let finished = loop {
        let c = within("clock", rogue.node.recv(&rogue.clock))
            .await
            .expect("open");
        if c.phase == v1::ClockPhase::Finished as i32 {
            break c;
        }
    };
    assert!(!finished.success);
    assert!(finished.reason.contains("at most 6"), "{}", finished.reason);
    // FINISHED carries the torque the plant accepted for its last step (for a recorder that
    // missed that command).
    assert!(
        finished.final_tau.len() == 4 && finished.final_tau.iter().all(|x| x.is_finite()),
        "{:?}",
        finished.final_tau
    );
    assert_eq!(
        finished.reason.matches("was refused").count(),
        1,
        "said once: {}",
        finished.reason
    );
    assert_eq!(
        refused.header.as_ref().map(|h| h.epoch),
        Some(1),
        "the Event belongs to run 1"
    );
    let out = within("plant", plant).await.expect("joined").expect("ok");
    assert!(!out.success, "{}", out.reason);
    eprintln!("7 coefficients: goal_rejected {took:?} after the plan");
    assert!(took < Duration::from_secs(2), "took {took:?}");

    // Run 2 on the same run id and the same dynamics service (a new epoch): the rest of the
    // contract, one goal each, while the clock runs.
    let plant = spawn_plant(
        &s[0],
        &topics,
        wmra_plant::Params {
            epoch: Some(2),
            ..Default::default()
        },
        &shutdown,
    );
    // Run 2 is up once its clock runs.
    loop {
        let c = within("run 2 clock", rogue.node.recv(&rogue.clock))
            .await
            .expect("open");
        if wmra_proto::epoch_of(&c) == 2 && c.phase == v1::ClockPhase::Running as i32 {
            break;
        }
    }
    type Break = fn(&mut v1::PlanResult);
    let cases: [(u64, Break, &[&str]); 2] = [
        (
            2,
            |p| coeffs(p).segments[0].duration = 0.0,
            &["segments[0].duration", "> 0"],
        ),
        (
            3,
            |p| coeffs(p).segments[0].joints[2].coeffs[3] = f64::NAN,
            &["segments[0].joints[2].coeffs[3]", "finite"],
        ),
    ];
    for (id, breaks, needles) in cases {
        rogue.goal.put(&goal(id, "rogue")).await.expect("put");
        let a = rogue.admission().await;
        assert_eq!(wmra_proto::epoch_of(&a), 2);
        let mut p = valid_plan(&a);
        breaks(&mut p);
        let sent = Instant::now();
        rogue.plan.put(&p).await.expect("put");
        let (ev, _) = rogue.event("goal_rejected", id).await;
        let took = sent.elapsed();
        for n in needles {
            assert!(ev.message.contains(n), "goal {id}: {}", ev.message);
        }
        eprintln!("goal {id}: goal_rejected {took:?} after the plan");
        assert!(took < Duration::from_secs(2), "goal {id} took {took:?}");
    }
    // A PlanResult not addressed to the goal (another goal id, no header, another planner's
    // name on this planner's key, another step) is refused with an Event and changes nothing:
    // the goal's own valid plan, sent after it, is the one tracked.
    let unaddressed: [(u64, Break, &str, &str); 4] = [
        (
            4,
            |p| p.goal_id = 99,
            "unaddressed_plan",
            "PlanResult.goal_id = 99 is not a goal admitted",
        ),
        (
            5,
            |p| p.header = None,
            "schema_mismatch",
            "header is missing",
        ),
        (
            6,
            |p| p.header = Some(wmra_proto::header_in("planner/default", 2)),
            "foreign_source",
            "only \"planner/rogue\" puts on this key",
        ),
        (
            7,
            |p| p.step += 1,
            "unaddressed_plan",
            "but goal 7 was admitted at step",
        ),
    ];
    for (id, breaks, code, needle) in unaddressed {
        rogue.goal.put(&goal(id, "rogue")).await.expect("put");
        let a = rogue.admission_of(id).await;
        let mut p = valid_plan(&a);
        breaks(&mut p);
        rogue.plan.put(&p).await.expect("put");
        let ev = rogue.refusal(code, needle).await;
        eprintln!("goal {id}: {code}: {}", ev.message);
        rogue.plan.put(&valid_plan(&a)).await.expect("put");
        // Tracked: the goal is not rejected, and no state waits for its plan (a waiting
        // plant re-sends the state after peer_timeout = 1 s, `torque_timeout`).
        let seen = rogue.events_during(Duration::from_millis(1500)).await;
        assert!(
            seen.iter()
                .all(|e| !(e.code == "goal_rejected" && e.goal_id == id)
                    && e.code != "torque_timeout"),
            "goal {id} after an unaddressed PlanResult and its own: {seen:?}"
        );
    }
    // And a valid plan still works: the goal is tracked.
    rogue.goal.put(&goal(8, "rogue")).await.expect("put");
    let a = rogue.admission().await;
    rogue.plan.put(&valid_plan(&a)).await.expect("put");
    let (ev, _) = rogue.event("goal_admitted", 8).await;
    assert_eq!(ev.step, Some(a.step));
    tokio::time::sleep(Duration::from_millis(500)).await;
    shutdown.fire();
    let out = within("plant", plant).await.expect("joined").expect("ok");
    eprintln!(
        "run 2 ended at step {} (goal 8 admitted at {})",
        out.last_step, a.step
    );
    assert!(out.last_step > a.step + 100, "{out:?}");
    within("dynamics", dynamics)
        .await
        .expect("joined")
        .expect("ok");
}

/// `wmra goal --wait` exits non-zero with the plant's reason, quickly, for a goal naming no
/// live planner and for one its planner rejects.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn wmra_goal_exits_non_zero_with_the_reason_when_a_goal_is_refused_or_rejected() {
    let dir = scratch("goal-refused");
    let mesh = Mesh::new("t-goal-refused", 4);
    let _planner = mesh.spawn(0, "planner", &[], &dir);
    let _dynamics = mesh.spawn(1, "dynamics", &[], &dir);
    let _plant = mesh.spawn(2, "plant", &[], &dir);
    // Warm up: a goal that works, so that every process is up.
    let ok = common::wmra()
        .arg("goal")
        .args(["0.2,0.3,0.25", "--duration", "0.2", "--id", "1"])
        .args(mesh.0.flags(3))
        .output()
        .expect("runs");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    for (args, needles) in [
        (
            vec!["0.2,0.3,0.25", "--planner", "nobody", "--id", "2"],
            vec!["refused", "\"nobody\"", "planners alive: [\"default\"]"],
        ),
        (
            vec!["1.0,0.2,0.2", "--id", "3"],
            vec!["goal 3 was rejected", "out_of_reach"],
        ),
    ] {
        let started = Instant::now();
        let out = common::wmra()
            .arg("goal")
            .args(&args)
            .args(["--wait", "60"])
            .args(mesh.0.flags(3))
            .output()
            .expect("runs");
        let took = started.elapsed();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        for n in needles {
            assert!(err.contains(n), "{args:?}: {err}");
        }
        eprintln!(
            "wmra goal {args:?}: exit {:?} after {took:?}",
            out.status.code()
        );
        // The process, its session and the plant's 1 s planner_timeout: far under --wait.
        assert!(took < Duration::from_secs(5), "{args:?} took {took:?}");
    }
}

/// Five plant runs back to back on one run id, against one long-lived planner and dynamics:
/// each finishes and each record equals the embedded run's.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn plant_runs_back_to_back_on_long_lived_services_each_match_the_embedded_run() {
    let dir = scratch("back-to-back");
    let mut o = RunOptions::new(GOAL);
    o.duration = Some(0.5);
    o.record = Some(dir.join("ref.jsonl"));
    o.run_id = "t-b2b-ref".into();
    let report = within("reference", embedded::run(o))
        .await
        .expect("reference run");
    assert!(report.outcome.success, "{}", report.outcome.reason);
    let reference = read_record(&dir.join("ref.jsonl"));

    let mesh = Mesh::new("t-b2b", 5);
    let _planner = mesh.spawn(0, "planner", &[], &dir);
    let _dynamics = mesh.spawn(1, "dynamics", &[], &dir);
    let runs: usize = std::env::var("WMRA_BACK_TO_BACK_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    for i in 0..runs {
        let record = dir.join(format!("run{i}.jsonl"));
        let mut bridge = mesh.spawn(
            2,
            "bridge",
            &["--record", record.to_str().expect("utf8")],
            &dir,
        );
        let mut plant = mesh.spawn(3, "plant", &common::PLANT_ONE_GOAL, &dir);
        let mut g = mesh.spawn(
            4,
            "goal",
            &[
                "0.2,0.3,0.25",
                "--duration",
                "0.5",
                "--start-time",
                "0",
                "--id",
                "1",
                "--wait",
                "120",
            ],
            &dir,
        );
        let status = g
            .wait_timeout(Duration::from_secs(150))
            .expect("goal client finishes");
        assert!(
            status.success(),
            "run {i}: goal client failed, logs in {}",
            dir.display()
        );
        for p in [&mut bridge, &mut plant] {
            let s = p.wait_timeout(Duration::from_secs(30));
            assert!(
                s.is_some_and(|s| s.success()),
                "run {i}: {} did not exit 0, logs in {}",
                p.name,
                dir.display()
            );
        }
        assert_bit_identical(&reference, &read_record(&record));
        eprintln!(
            "back-to-back run {i}: identical ({} steps)",
            reference.len()
        );
    }
}

/// A dynamics service restarted mid-run loads the real planner's history and answers exactly
/// as the one it replaces; a repeated state gets the same command.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_restarted_dynamics_service_reloads_the_history_and_answers_identically() {
    let run = "t-dyn-restart";
    let topics = Topics::new(run).expect("topics");
    let s = loopback_mesh(run, 4).await.expect("sessions");
    let shutdown = Shutdown::new();
    let planner = {
        let cfg = wmra_planner::Config {
            topics: topics.clone(),
            instance: "default".into(),
            model: Chain::default(),
            params: Default::default(),
        };
        let (sess, sig) = (s[1].clone(), shutdown.signal());
        tokio::spawn(async move { wmra_planner::run(&sess, cfg, sig).await })
    };
    let first = Shutdown::new();
    let d1 = spawn_dynamics(&s[2], &topics, first.clone());
    // The test is the plant.
    let b = Node::join(&s[0], topics.clone(), "plant", "test")
        .await
        .expect("join");
    let torques: Sub<v1::TorqueCommand> = b.subscriber(topics.torque()).await.expect("sub");
    let node = b.announce().await.expect("announce");
    let state_pub = node.publisher(topics.state()).await.expect("pub");
    let admission_pub = node
        .publisher(topics.admission("default"))
        .await
        .expect("pub");
    for who in ["planner", "dynamics"] {
        let mut l = Liveness::watch(&s[0], topics.alive_any(who))
            .await
            .expect("watch");
        assert!(l.wait_any(T).await.expect("live"), "{who}");
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let epoch = 42;
    let q0 = Vector4::new(1.0, 0.6, 1.2, 0.2);
    let state = |step: u64, q: Vector4<f64>, qd: Vector4<f64>, admitted: bool| v1::JointState {
        header: Some(wmra_proto::header_in("plant/test", epoch)),
        step,
        t: step as f64 * 1e-3,
        q: q.iter().copied().collect(),
        qd: qd.iter().copied().collect(),
        tool: None,
        admitted_goals: if admitted {
            vec![v1::AdmittedGoal {
                goal_id: 7,
                planner: "default".into(),
                step: 0,
            }]
        } else {
            vec![]
        },
        applied_tau: vec![],
        latest_goal: None,
    };
    let p = wmra_model::kinematics::tool_position(
        &Model::default(),
        &Vector4::new(1.4, 0.5, 0.9, 0.25),
    );
    let mut g = goal(7, "");
    g.target = Some(wmra_proto::check::to_vec3([p.x, p.y, p.z]));
    g.duration = None;
    let s10 = state(10, q0, Vector4::zeros(), true);
    let s11 = state(
        11,
        q0 + Vector4::new(1e-4, -2e-4, 3e-4, 1e-5),
        Vector4::new(0.01, -0.02, 0.03, 0.001),
        false,
    );
    let adm = v1::Admission {
        header: Some(wmra_proto::header_in("plant/test", epoch)),
        step: 10,
        t: 0.01,
        q: s10.q.clone(),
        qd: s10.qd.clone(),
        goal: Some(g),
    };
    admission_pub.put(&adm).await.expect("put");
    state_pub.put(&s10).await.expect("put");
    let torque = || async { within("torque", node.recv(&torques)).await.expect("open") };
    let cmd10 = torque().await;
    assert_eq!((cmd10.step, cmd10.goal_id), (10, 7));
    state_pub.put(&s11).await.expect("put");
    let cmd11 = torque().await;
    assert_eq!((cmd11.step, cmd11.goal_id), (11, 7));
    assert_eq!(cmd11.header.as_ref().map(|h| h.epoch), Some(epoch));
    // An earlier state of the run (as a plant resumed from a checkpoint re-sends) and a
    // repeated one get the same commands as the first time.
    state_pub.put(&s10).await.expect("put");
    state_pub.put(&s11).await.expect("put");
    assert_eq!(torque().await, cmd10);
    assert_eq!(torque().await, cmd11);

    // Restart: stop the first instance, close its session, start a new one elsewhere.
    first.fire();
    within("stop", d1).await.expect("joined").expect("ok");
    let _ = s[2].close().await;
    let mut gone = Liveness::watch(&s[0], topics.alive_any("dynamics"))
        .await
        .expect("watch");
    within("gone", async {
        loop {
            gone.poll();
            if !gone.any() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    let d2 = spawn_dynamics(&s[3], &topics, shutdown.clone());
    let mut l = Liveness::watch(&s[0], topics.alive_any("dynamics"))
        .await
        .expect("watch");
    assert!(l.wait_any(T).await.expect("live"));
    tokio::time::sleep(Duration::from_millis(200)).await;
    state_pub.put(&s11).await.expect("put");
    assert_eq!(torque().await, cmd11, "bit-identical after the restart");
    state_pub
        .put(&state(12, q0, Vector4::zeros(), false))
        .await
        .expect("put");
    let cmd12 = torque().await;
    assert_eq!((cmd12.step, cmd12.goal_id), (12, 7));
    shutdown.fire();
    for t in [planner, d2] {
        within("stop", t).await.expect("joined").expect("ok");
    }
}

/// Runs in a row, each writing every step from 0: the plant waits for the bridge on its own
/// session. `WMRA_CONSECUTIVE_RUNS` sets how many (default 20; the long form, 200, is in
/// BENCHMARKS.md).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn consecutive_embedded_runs_each_record_every_step_from_0() {
    let dir = scratch("consecutive");
    let runs: usize = std::env::var("WMRA_CONSECUTIVE_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    for i in 0..runs {
        let record = dir.join(format!("r{i}.jsonl"));
        let mut o = RunOptions::new(GOAL);
        o.duration = Some(0.05);
        o.record = Some(record.clone());
        o.run_id = format!("t-consecutive-{i}");
        let report = within("run", embedded::run(o)).await.expect("run");
        assert!(report.outcome.success, "run {i}: {}", report.outcome.reason);
        let lines = read_record(&record);
        assert_eq!(lines.first().map(|l| l.step), Some(0), "run {i}");
        assert_eq!(
            lines.len() as u64,
            report.outcome.last_step + 1,
            "run {i}: every step"
        );
        assert!(lines.iter().enumerate().all(|(k, l)| l.step == k as u64));
    }
    eprintln!("{runs} consecutive runs: every record complete from step 0");
}
