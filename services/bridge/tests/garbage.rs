//! Garbage, wrong schema versions and NaN on every topic the bridge subscribes to: each is
//! refused with an Event naming the key, nothing panics, and the run still ends cleanly.

mod common;

use std::collections::BTreeSet;

use common::*;
use wmra_bridge::Params;
use wmra_bus::Sub;
use wmra_proto::v1;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_every_topic_becomes_events() {
    let mut rig = Rig::new("bridge-garbage").await;
    let events: Sub<v1::Event> = wmra_bus::subscribe(&rig.session, rig.topics.event())
        .await
        .expect("sub");
    let tmp_path = TempFile::new("garbage.jsonl");
    rig.plant.set_epoch(EPOCH);
    rig.dynamics.set_epoch(EPOCH);
    let path = tmp_path.path();
    let cfg = rig.config(Params::default(), Some(path.clone()));
    let h = rig.start(cfg, None).await;

    let pubs = [
        (&rig.state, rig.topics.record_state()),
        (&rig.torque, rig.topics.record_torque()),
        // The bridge reads every planner's results and admissions through one wildcard
        // subscription each.
        (&rig.plan, rig.topics.plan_all()),
        (&rig.admission, rig.topics.admission_all()),
        (&rig.event, rig.topics.event()),
        (&rig.clock, rig.topics.clock()),
    ];
    for (p, _) in &pubs {
        p.put_bytes(b"\xff\xff garbage \x00".to_vec())
            .await
            .expect("put");
    }
    // A wrong schema version, a NaN state and a short torque.
    let mut s = state(&rig, 0);
    s.header = Some(v1::Header {
        schema: 99,
        source: "plant/x".into(),
        epoch: 0,
    });
    rig.put_state(&s).await;
    let mut s = state(&rig, 0);
    s.q[2] = f64::NAN;
    rig.put_state(&s).await;
    let mut c = torque(&rig, 0);
    c.tau.pop();
    rig.put_torque(&c).await;

    // Nine refusals, each an Event from the bridge naming the key.
    let mut keys = BTreeSet::new();
    let mut codes = BTreeSet::new();
    let mut seen = 0;
    while seen < 9 {
        let ev = within("event", rig.dynamics.recv(&events))
            .await
            .expect("open");
        if ev.source != "bridge" {
            continue;
        }
        seen += 1;
        codes.insert(ev.code.clone());
        for (_, key) in &pubs {
            if ev.message.contains(&format!("on {key}:")) {
                keys.insert(key.clone());
            }
        }
    }
    assert_eq!(keys.len(), pubs.len(), "{keys:?}");

    // Then a proper step 0 and the end.
    rig.put_state(&state(&rig, 0)).await;
    rig.put_torque(&torque(&rig, 0)).await;
    rig.finished(0, 0.0).await;

    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert!(summary.finished, "{summary:?}");
    assert_eq!(summary.steps_written, 1);
    assert_eq!(summary.refused, 9, "{summary:?}");
    assert!(codes.contains("decode_error"), "{codes:?}");
    assert!(codes.contains("schema_mismatch"), "{codes:?}");
    assert!(codes.contains("invalid_field"), "{codes:?}");
    let text = std::fs::read_to_string(&path).expect("read");
    assert_eq!(text.lines().count(), 1);

    // Its record complete, the bridge says so in the run's epoch (the plant, waiting for its
    // recorder, serves its history until it hears it).
    loop {
        let ev = within("record_complete", rig.dynamics.recv(&events))
            .await
            .expect("open");
        if ev.code == wmra_proto::topics::code::RECORD_COMPLETE {
            assert_eq!(wmra_proto::epoch_of(&ev), EPOCH, "{ev:?}");
            assert_eq!(ev.step, Some(0), "{ev:?}");
            assert!(ev.message.contains("every step through"), "{ev:?}");
            break;
        }
    }
}

/// The run's epoch in this test (the rig's plant speaks in it).
const EPOCH: u64 = 41;
