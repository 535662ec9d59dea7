//! The bus layer over loopback Zenoh: flags into config, typed pub/sub, refusal Events.

use std::time::Duration;
use wmra_bus::*;
use wmra_proto::v1;

#[test]
fn flags_become_config() {
    let a = ZenohArgs::loopback("r", vec![tcp_local(7001)], vec![tcp_local(7002)]);
    let cfg = a.to_config().expect("valid");
    let s = format!("{cfg}");
    assert!(s.contains("7001") && s.contains("7002"), "{s}");
}

#[test]
fn bad_endpoint_names_the_flag() {
    let a = ZenohArgs::loopback("r", vec!["nonsense".into()], vec![]);
    let e = a.to_config().expect_err("refused");
    assert!(e.to_string().starts_with("--listen"), "{e}");
    let b = ZenohArgs::loopback("a/b", vec![], vec![]);
    assert!(b
        .topics()
        .expect_err("bad run")
        .to_string()
        .contains("--run"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn typed_pub_sub_and_events_over_loopback() {
    let ports = free_local_ports(2).expect("ports");
    let a = ZenohArgs::loopback("bus-test", vec![tcp_local(ports[0])], vec![]);
    let b = ZenohArgs::loopback(
        "bus-test",
        vec![tcp_local(ports[1])],
        vec![tcp_local(ports[0])],
    );
    let sa = a.open().await.expect("open a");
    let sb = b.open().await.expect("open b");
    let topics = a.topics().expect("topics");
    let rx_builder = Node::join(&sb, topics.clone(), "plant", "t")
        .await
        .expect("node");
    let states: Sub<v1::JointState> = rx_builder.subscriber(topics.state()).await.expect("sub");
    let events: Sub<v1::Event> = rx_builder.subscriber(topics.event()).await.expect("sub");
    let rx = rx_builder.announce().await.expect("announce");
    let mut live = Liveness::watch(&sa, topics.alive_any("plant"))
        .await
        .expect("watch");
    assert!(live.wait_any(Duration::from_secs(10)).await.expect("live"));
    let tx = Node::join(&sa, topics.clone(), "cli", "t")
        .await
        .expect("node")
        .announce()
        .await
        .expect("announce");
    let publ = tx.publisher(topics.state()).await.expect("pub");
    tokio::time::sleep(Duration::from_millis(300)).await;
    publ.put_bytes(b"garbage".to_vec()).await.expect("put");
    // A state from a client (not the plant) is refused too: only the plant sends states.
    let foreign = v1::JointState {
        header: Some(tx.header()),
        step: 2,
        ..Default::default()
    };
    publ.put(&foreign).await.expect("put");
    let msg = v1::JointState {
        header: Some(wmra_proto::header("plant/t")),
        step: 3,
        ..Default::default()
    };
    publ.put(&msg).await.expect("put");
    let got = tokio::time::timeout(Duration::from_secs(10), rx.recv(&states))
        .await
        .expect("in time")
        .expect("open");
    assert_eq!(got.step, 3);
    // Two refusals of two codes: an Event each (a refusal is folded only into one of its
    // own code).
    let mut evs = Vec::new();
    let mut counted = 0;
    while counted < 2 {
        let ev = tokio::time::timeout(Duration::from_secs(10), rx.recv(&events))
            .await
            .expect("in time")
            .expect("open");
        counted += 1 + wmra_bus::folded_count(&ev.message);
        evs.push(ev);
    }
    assert_eq!(counted, 2, "{evs:?}");
    assert_eq!(evs[0].code, "decode_error");
    assert!(
        evs[0].message.contains("wmra/bus-test/state"),
        "{}",
        evs[0].message
    );
    if let Some(ev) = evs.get(1) {
        assert_eq!(ev.code, "foreign_source");
        assert!(
            ev.message.contains("JointState.header.source = \"cli/t\""),
            "{}",
            ev.message
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusals_are_folded_per_code_and_every_one_is_counted() {
    let ports = free_local_ports(2).expect("ports");
    let a = ZenohArgs::loopback("bus-fold", vec![tcp_local(ports[0])], vec![]);
    let b = ZenohArgs::loopback(
        "bus-fold",
        vec![tcp_local(ports[1])],
        vec![tcp_local(ports[0])],
    );
    let sa = a.open().await.expect("open a");
    let sb = b.open().await.expect("open b");
    let topics = a.topics().expect("topics");
    let rx_b = Node::join(&sb, topics.clone(), "cli", "rx")
        .await
        .expect("node");
    let events: Sub<v1::Event> = rx_b.subscriber(topics.event()).await.expect("sub");
    let rx = rx_b.announce().await.expect("announce");
    let mut live = Liveness::watch(&sa, topics.alive_any("cli"))
        .await
        .expect("watch");
    assert!(live.wait_any(Duration::from_secs(10)).await.expect("live"));
    let tx = Node::join(&sa, topics.clone(), "plant", "t")
        .await
        .expect("node")
        .announce()
        .await
        .expect("announce");
    // Give the declarations time to reach both sides on a loaded machine.
    tokio::time::sleep(Duration::from_secs(1)).await;
    // 500 refusals of one code and 3 of another within a fraction of a second, and Events
    // that are not refusals: those all go out.
    for i in 0..500 {
        tx.event(EventSpec::refusal(
            "goal_refused",
            format!("goal {i} refused"),
        ))
        .await;
    }
    for _ in 0..3 {
        tx.event(EventSpec::refusal("decode_error", "garbage"))
            .await;
    }
    for i in 0..5 {
        tx.event(EventSpec::info("goal_admitted", format!("goal {i}")))
            .await;
    }
    // The counts folded in go out a second later.
    let mut per_code = std::collections::BTreeMap::<String, (u64, u64)>::new();
    let until = tokio::time::Instant::now() + Duration::from_secs(5);
    while let Ok(e) = tokio::time::timeout_at(until, rx.recv(&events)).await {
        let e = e.expect("open");
        let c = per_code.entry(e.code.clone()).or_default();
        c.0 += 1;
        c.1 += 1 + folded_count(&e.message);
    }
    assert_eq!(per_code["goal_refused"], (2, 500), "{per_code:?}");
    assert_eq!(per_code["decode_error"], (2, 3), "{per_code:?}");
    assert_eq!(per_code["goal_admitted"], (5, 5), "{per_code:?}");
    // What is still folded in when a node goes away is published then.
    for _ in 0..10 {
        tx.event(EventSpec::refusal("torque_refused", "x")).await;
    }
    drop(tx);
    let mut n = 0;
    let until = tokio::time::Instant::now() + Duration::from_secs(2);
    while let Ok(e) = tokio::time::timeout_at(until, rx.recv(&events)).await {
        let e = e.expect("open");
        if e.code == "torque_refused" {
            n += 1 + folded_count(&e.message);
        }
    }
    assert_eq!(n, 10);
}
