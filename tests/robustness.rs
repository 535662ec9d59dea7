//! Bad input on the bus: garbage, a wrong schema version, NaN, unreachable goals, absurd
//! torques, a silent peer. Every one becomes an Event; nothing panics or hangs.

use std::collections::BTreeSet;
use std::time::Duration;

use tokio::task::JoinHandle;
use wmra_bus::{Node, Sub};
use wmra_model::chain::Chain;
use wmra_model::{dynamics, Model, Vector4};
use wmra_proto::topics::Topics;
use wmra_proto::v1;
use wmra_sim::embedded::{loopback_mesh, Shutdown};

const T: Duration = Duration::from_secs(30);

async fn next<T: wmra_proto::Headed>(node: &Node, sub: &Sub<T>) -> T {
    tokio::time::timeout(T, node.recv(sub))
        .await
        .expect("message in time")
        .expect("subscription open")
}

fn wrong_schema<M: prost::Message + Default>(mut f: impl FnMut(&mut M)) -> Vec<u8> {
    let mut m = M::default();
    f(&mut m);
    m.encode_to_vec()
}

fn bad_header() -> Option<v1::Header> {
    Some(v1::Header {
        schema: 999,
        source: "test".into(),
        epoch: 0,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn every_topic_fed_garbage_wrong_schema_or_nan_gives_events_and_the_system_still_works() {
    let run = "t-garbage";
    let topics = Topics::new(run).expect("topics");
    let s = loopback_mesh(run, 5).await.expect("sessions");
    let shutdown = Shutdown::new();
    let model = Model::default();
    let mut tasks: Vec<JoinHandle<anyhow::Result<()>>> = Vec::new();
    {
        let cfg = wmra_planner::Config {
            topics: topics.clone(),
            instance: "default".into(),
            model: Chain::straight(model.clone()),
            params: Default::default(),
        };
        let (sess, sig) = (s[0].clone(), shutdown.signal());
        tasks.push(tokio::spawn(async move {
            wmra_planner::run(&sess, cfg, sig).await
        }));
        let cfg = wmra_dynamics::Config {
            topics: topics.clone(),
            instance: "main".into(),
            model: Chain::straight(model.clone()),
            params: Default::default(),
        };
        let (sess, sig) = (s[1].clone(), shutdown.signal());
        tasks.push(tokio::spawn(async move {
            wmra_dynamics::run(&sess, cfg, sig).await
        }));
        let cfg = wmra_bridge::Config {
            topics: topics.clone(),
            instance: "main".into(),
            model: Chain::straight(model.clone()),
            params: Default::default(),
            record: None,
            mcap: None,
            rerun: wmra_bridge::RerunSink::None,
        };
        let (sess, sig) = (s[2].clone(), shutdown.signal());
        tasks.push(tokio::spawn(async move {
            wmra_bridge::run(&sess, cfg, None, sig).await.map(|_| ())
        }));
    }
    let b = Node::join(&s[4], topics.clone(), "cli", "garbage")
        .await
        .expect("node");
    let events = b
        .subscriber::<v1::Event>(topics.event())
        .await
        .expect("sub");
    let plans = b
        .subscriber::<v1::PlanResult>(topics.plan_all())
        .await
        .expect("sub");
    let states = b
        .subscriber::<v1::JointState>(topics.state())
        .await
        .expect("sub");
    let node = b.announce().await.expect("announce");
    for who in ["planner", "dynamics", "bridge"] {
        let mut l = wmra_bus::Liveness::watch(&s[4], topics.alive_any(who))
            .await
            .expect("watch");
        assert!(l.wait_any(T).await.expect("live"), "{who} up");
    }
    let plant = {
        let cfg = wmra_plant::Config {
            topics: topics.clone(),
            instance: "main".into(),
            model: Chain::straight(model.clone()),
            params: wmra_plant::Params::default(),
        };
        wmra_plant::spawn(&s[3], cfg, shutdown.signal())
    };
    let mut l = wmra_bus::Liveness::watch(&s[4], topics.alive_any("plant"))
        .await
        .expect("watch");
    assert!(l.wait_any(T).await.expect("live"));
    // The plant runs (holding): states flow.
    let first = next(&node, &states).await;

    let keys = [
        topics.goal(),
        topics.plan("default"),
        topics.state(),
        topics.torque(),
        topics.control(),
        topics.clock(),
        topics.admission("default"),
        // The bridge's copies of the control path.
        topics.record_state(),
        topics.record_torque(),
    ];
    let mut pubs = Vec::new();
    for k in &keys {
        pubs.push(node.publisher(k.clone()).await.expect("pub"));
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    for p in &pubs {
        p.put_bytes(b"\xff\xfe this is not protobuf".to_vec())
            .await
            .expect("put");
    }
    let wrong: [Vec<u8>; 9] = [
        wrong_schema::<v1::Goal>(|m| m.header = bad_header()),
        wrong_schema::<v1::PlanResult>(|m| m.header = bad_header()),
        wrong_schema::<v1::JointState>(|m| m.header = bad_header()),
        wrong_schema::<v1::TorqueCommand>(|m| m.header = bad_header()),
        wrong_schema::<v1::ClockControl>(|m| m.header = bad_header()),
        wrong_schema::<v1::ClockStatus>(|m| m.header = bad_header()),
        wrong_schema::<v1::Admission>(|m| m.header = bad_header()),
        wrong_schema::<v1::JointState>(|m| m.header = bad_header()),
        wrong_schema::<v1::TorqueCommand>(|m| m.header = bad_header()),
    ];
    for (p, bytes) in pubs.iter().zip(wrong) {
        p.put_bytes(bytes).await.expect("put");
    }
    // NaN where numbers go: a goal and a state (a state with the schema right but q NaN).
    let nan_goal = v1::Goal {
        header: Some(node.header()),
        id: 5,
        target: Some(wmra_proto::check::to_vec3([f64::NAN, 0.2, 0.2])),
        ..Default::default()
    };
    pubs[0].put(&nan_goal).await.expect("put");
    let nan_state = v1::JointState {
        // In the plant's name (a state from anyone else is refused before its fields are read).
        header: Some(wmra_proto::header("plant/garbage")),
        step: first.step,
        t: first.t,
        q: vec![f64::NAN; 4],
        qd: vec![0.0; 4],
        ..Default::default()
    };
    pubs[2].put(&nan_state).await.expect("put");
    // An unreachable goal.
    let far = v1::Goal {
        header: Some(node.header()),
        id: 6,
        target: Some(wmra_proto::check::to_vec3([2.0, 0.0, 0.0])),
        ..Default::default()
    };
    pubs[0].put(&far).await.expect("put");

    // Collect events until every topic has been complained about and the goals answered.
    let mut refused_on = BTreeSet::new();
    let mut codes = BTreeSet::new();
    let deadline = tokio::time::Instant::now() + T;
    while tokio::time::Instant::now() < deadline {
        let Ok(ev) = tokio::time::timeout(Duration::from_secs(5), node.recv(&events)).await else {
            break;
        };
        let ev = ev.expect("open");
        codes.insert(ev.code.clone());
        for k in &keys {
            // The services read every planner's results through one subscription, `plan/*`.
            let read_on = if *k == topics.plan("default") {
                topics.plan_all()
            } else {
                k.clone()
            };
            if ev.message.contains(&format!("on {read_on}:")) {
                refused_on.insert(k.clone());
            }
        }
        if refused_on.len() == keys.len()
            && codes.contains("goal_refused")
            && codes.contains("out_of_reach")
            && codes.iter().any(|c| c.contains("state"))
        {
            break;
        }
    }
    assert_eq!(
        refused_on.len(),
        keys.len(),
        "refusals per topic: {refused_on:?}; codes {codes:?}"
    );
    assert!(
        codes.contains("decode_error") && codes.contains("schema_mismatch"),
        "{codes:?}"
    );
    assert!(
        codes.contains("goal_refused"),
        "NaN goal refused: {codes:?}"
    );
    assert!(
        codes.contains("out_of_reach"),
        "unreachable goal: {codes:?}"
    );
    assert!(
        codes.iter().any(|c| c.contains("state")),
        "NaN state refused: {codes:?}"
    );
    let rejected = loop {
        let p = next(&node, &plans).await;
        if p.goal_id == 6 {
            break p;
        }
    };
    assert!(matches!(
        rejected.outcome,
        Some(v1::plan_result::Outcome::Rejected(ref r)) if r.code == "out_of_reach"
    ));

    // Still working: a good goal is planned and the plant keeps stepping.
    let good = v1::Goal {
        header: Some(node.header()),
        id: 7,
        target: Some(wmra_proto::check::to_vec3([0.2, 0.3, 0.25])),
        duration: Some(0.5),
        ..Default::default()
    };
    pubs[0].put(&good).await.expect("put");
    let accepted = loop {
        let p = next(&node, &plans).await;
        if p.goal_id == 7 {
            break p;
        }
    };
    assert!(matches!(
        accepted.outcome,
        Some(v1::plan_result::Outcome::Trajectory(_))
    ));
    let later = loop {
        let st = next(&node, &states).await;
        if st.step > accepted.step + 100 {
            break st;
        }
    };
    assert!(later.q.iter().all(|x| x.is_finite()));

    shutdown.fire();
    let out = tokio::time::timeout(T, plant)
        .await
        .expect("plant stops")
        .expect("no panic");
    assert!(out.is_ok(), "{out:?}");
    for t in tasks {
        let r = tokio::time::timeout(T, t)
            .await
            .expect("stops")
            .expect("no panic");
        assert!(r.is_ok(), "{r:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn absurd_torques_are_refused_with_a_safe_hold_and_a_silent_peer_gets_the_state_again() {
    let run = "t-torque";
    let topics = Topics::new(run).expect("topics");
    let s = loopback_mesh(run, 2).await.expect("sessions");
    let model = Model::default();
    let shutdown = Shutdown::new();
    // The test is the dynamics service.
    let b = Node::join(&s[1], topics.clone(), "dynamics", "fake")
        .await
        .expect("node");
    let states = b
        .subscriber::<v1::JointState>(topics.state())
        .await
        .expect("sub");
    let events = b
        .subscriber::<v1::Event>(topics.event())
        .await
        .expect("sub");
    let node = b.announce().await.expect("announce");
    let torque = node.publisher(topics.torque()).await.expect("pub");
    let params = wmra_plant::Params {
        peer_timeout: 0.3,
        ..Default::default()
    };
    let q0 = Vector4::from_column_slice(&params.initial_q(&Chain::default()).as_slice()[..4]);
    let plant = {
        let cfg = wmra_plant::Config {
            topics: topics.clone(),
            instance: "main".into(),
            model: Chain::straight(model.clone()),
            params,
        };
        wmra_plant::spawn(&s[0], cfg, shutdown.signal())
    };
    // Answers carry the state's epoch, as the dynamics service's do.
    let answer = |st: &v1::JointState, tau: Vec<f64>| v1::TorqueCommand {
        header: Some(wmra_proto::header_in(
            "dynamics/fake",
            wmra_proto::epoch_of(st),
        )),
        step: st.step,
        tau,
        ..Default::default()
    };
    let mut seen = Vec::new();
    let mut resent = false;
    while seen.len() < 8 {
        let st = next(&node, &states).await;
        seen.push(st.step);
        let q = Vector4::from_column_slice(&st.q);
        let g = dynamics::gravity_terms(&model, &q);
        let tau = match st.step {
            0 => vec![f64::NAN, 0.0, 0.0, 0.0],
            1 => vec![0.0, 1e9, 0.0, 0.0],
            2 => vec![0.0; 3],
            // Stay silent once at step 4: the plant must re-send state 4, not skip it.
            4 if !resent => {
                resent = true;
                continue;
            }
            _ => g.iter().copied().collect(),
        };
        torque.put(&answer(&st, tau)).await.expect("put");
    }
    assert_eq!(
        seen,
        vec![0, 1, 2, 3, 4, 4, 5, 6],
        "state 4 re-sent once, no step lost or doubled"
    );
    let mut codes = Vec::new();
    while let Ok(Ok(ev)) =
        tokio::time::timeout(Duration::from_millis(500), node.recv(&events)).await
    {
        if ev.code == "torque_refused" {
            codes.push(ev.message.clone());
        }
        if ev.code == "torque_timeout" {
            codes.push("timeout".into());
        }
    }
    assert!(
        codes
            .iter()
            .any(|m| m.contains("tau[0]") && m.contains("finite")),
        "{codes:?}"
    );
    assert!(
        codes
            .iter()
            .any(|m| m.contains("tau[1] (theta2)") && m.contains("absurd")),
        "{codes:?}"
    );
    assert!(codes.iter().any(|m| m.contains("3 entries")), "{codes:?}");
    assert!(codes.iter().any(|m| m == "timeout"), "{codes:?}");
    // The safe hold kept the arm where it was.
    let last = next(&node, &states).await;
    let q = Vector4::from_column_slice(&last.q);
    assert!((q - q0).amax() < 1e-6, "{q:?}");
    shutdown.fire();
    let out = tokio::time::timeout(T, plant)
        .await
        .expect("stops")
        .expect("no panic");
    assert!(out.is_ok(), "{out:?}");
}
