//! The planner over two loopback Zenoh sessions (multicast scouting off, explicit endpoints):
//! an Admission yields a PlanResult carrying its epoch, the history queryable answers it,
//! garbage on `admission/<name>` yields an Event and nothing else.

use std::time::Duration;
use wmra_testkit::{within, BOUND as T};

use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, Sub, ZenohArgs};
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_planner::{Config, Params};
use wmra_proto::check::to_vec3;
use wmra_proto::v1;
use wmra_wire::codec::trajectory_from_proto;

/// The next Event published by `source`.
async fn event_from(node: &Node, events: &Sub<v1::Event>, source: &str) -> v1::Event {
    loop {
        let ev = within("event", node.recv(events)).await.expect("open");
        if ev.header.as_ref().is_some_and(|h| h.source == source) {
            return ev;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_admission_gives_a_plan_result() {
    let ports = free_local_ports(2).expect("ports");
    let run = "planner-loopback";
    let a = ZenohArgs::loopback(run, vec![tcp_local(ports[0])], vec![]);
    let b = ZenohArgs::loopback(run, vec![tcp_local(ports[1])], vec![tcp_local(ports[0])]);
    let sa = within("open a", a.open()).await.expect("open a");
    let sb = within("open b", b.open()).await.expect("open b");
    let topics = a.topics().expect("topics");

    // The client side: subscribers first, then wait for the planner's token.
    let client_b = within("join", Node::join(&sb, topics.clone(), "cli", "test"))
        .await
        .expect("join");
    let plans: Sub<v1::PlanResult> = within("sub", client_b.subscriber(topics.plan_all()))
        .await
        .expect("sub");
    let events: Sub<v1::Event> = within("sub", client_b.subscriber(topics.event()))
        .await
        .expect("sub");
    let client = within("announce", client_b.announce()).await.expect("node");
    let mut alive = within(
        "watch",
        Liveness::watch(&sb, topics.alive("planner", "default")),
    )
    .await
    .expect("watch");

    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let cfg = Config {
        topics: topics.clone(),
        instance: "default".into(),
        model: Chain::default(),
        params: Params::default(),
    };
    let session = sa.clone();
    let planner = tokio::spawn(async move {
        wmra_planner::run(&session, cfg, async {
            let _ = stop_rx.await;
        })
        .await
    });
    assert!(within("alive", alive.wait_any(T)).await.expect("live"));
    tokio::time::sleep(Duration::from_millis(200)).await;

    let admissions = within("pub", client.publisher(topics.admission("default")))
        .await
        .expect("pub");

    // Garbage on `admission/default`: an Event, no crash.
    within("put", admissions.put_bytes(b"\xff\x00garbage".to_vec()))
        .await
        .expect("put");
    let ev = event_from(&client, &events, "planner/default").await;
    assert_eq!(ev.code, "decode_error");
    assert!(
        ev.message
            .contains("wmra/planner-loopback/admission/default"),
        "{}",
        ev.message
    );

    // The admission of a goal.
    let m = Chain::default();
    let p = m.tool_position(&Vector5::new(1.3, 0.4, 1.0, 0.2, 0.0));
    let goal = v1::Goal {
        header: Some(client.header()),
        id: 42,
        target: Some(to_vec3([p.x, p.y, p.z])),
        duration: Some(1.5),
        ..Default::default()
    };
    let admission = v1::Admission {
        header: Some(wmra_proto::header_in("plant/main", 77)),
        step: 100,
        t: 0.1,
        q: vec![1.0, 0.6, 1.2, 0.2],
        qd: vec![0.0; 4],
        goal: Some(goal),
    };
    within("put", admissions.put(&admission))
        .await
        .expect("put");
    let result = within("plan", client.recv(&plans)).await.expect("open");
    assert_eq!((result.goal_id, result.step), (42, 100));
    assert_eq!(result.header.as_ref().map(|h| h.epoch), Some(77));
    let Some(v1::plan_result::Outcome::Trajectory(tr)) = &result.outcome else {
        panic!("not a trajectory: {result:?}");
    };
    let tr = trajectory_from_proto(tr, 4).expect("valid trajectory");
    assert_eq!(tr.start_time(), 0.1);
    approx::assert_relative_eq!(tr.end_time(), 1.6, epsilon = 1e-12);

    // The history queryable holds it.
    let replies = within("get", async {
        sb.get(topics.plan_history_all())
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(T)
            .await
    })
    .await
    .expect("get");
    let mut got = Vec::new();
    while let Ok(Ok(reply)) = tokio::time::timeout(T, replies.recv_async()).await {
        let sample = reply.result().expect("ok reply");
        got.push(
            wmra_proto::decode::<v1::PlanResult>(&sample.payload().to_bytes()).expect("decodes"),
        );
    }
    assert_eq!(got, vec![result.clone()]);

    // More garbage; the planner keeps going.
    within("put", admissions.put_bytes(vec![0x0a, 0x80]))
        .await
        .expect("put");
    let ev = event_from(&client, &events, "planner/default").await;
    assert_eq!(ev.code, "decode_error");

    stop_tx.send(()).expect("planner running");
    within("stop", planner)
        .await
        .expect("joined")
        .expect("run returns Ok on shutdown");
}
