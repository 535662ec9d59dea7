//! The Rerun recording, read back in process: the bridge logs into `RecordingStream::memory()`
//! and the test decodes every chunk (`Chunk::from_arrow_msg`) and checks entities, components,
//! timelines, values and the number of logged steps, for a bridge that joins a run mid-way.

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::*;
use rerun::log::{Chunk, LogMsg};
use wmra_bridge::{paths, Params, SIM_TIME, STEP};
use wmra_model::{kinematics, Model, Vector4};
use wmra_proto::v1;

#[derive(Debug, Default)]
struct Entity {
    static_chunks: usize,
    temporal_rows: usize,
    components: BTreeSet<String>,
    timelines: BTreeSet<String>,
    steps: BTreeSet<i64>,
    sim_time_nanos: BTreeMap<i64, i64>,
    first_msg: usize,
}

struct Decoded {
    entities: BTreeMap<String, Entity>,
    chunks: Vec<(usize, Chunk)>,
    blueprint_msgs: usize,
    activations: usize,
}

fn decode(msgs: &[LogMsg]) -> Decoded {
    let mut entities: BTreeMap<String, Entity> = BTreeMap::new();
    let mut chunks = Vec::new();
    let mut blueprint_msgs = 0;
    let mut activations = 0;
    for (i, m) in msgs.iter().enumerate() {
        match m {
            LogMsg::ArrowMsg(store, arrow) => {
                if store.kind() == rerun::StoreKind::Blueprint {
                    blueprint_msgs += 1;
                    continue;
                }
                let chunk = Chunk::from_arrow_msg(arrow).expect("chunk decodes");
                let path = chunk.entity_path().to_string();
                let path = path.trim_start_matches('/').to_string();
                let e = entities.entry(path).or_insert_with(|| Entity {
                    first_msg: i,
                    ..Default::default()
                });
                for d in chunk.components().component_descriptors() {
                    e.components.insert(d.component.as_str().to_string());
                }
                if chunk.is_static() {
                    e.static_chunks += 1;
                } else {
                    e.temporal_rows += chunk.num_rows();
                    for name in chunk.timelines().keys() {
                        e.timelines.insert(name.as_str().to_string());
                    }
                    let steps = chunk
                        .timelines()
                        .get(&STEP.into())
                        .map(|c| c.times_raw().to_vec());
                    let times = chunk
                        .timelines()
                        .get(&SIM_TIME.into())
                        .map(|c| c.times_raw().to_vec());
                    if let (Some(steps), Some(times)) = (steps, times) {
                        for (s, t) in steps.iter().zip(&times) {
                            e.steps.insert(*s);
                            e.sim_time_nanos.insert(*s, *t);
                        }
                    }
                }
                chunks.push((i, chunk));
            }
            LogMsg::BlueprintActivationCommand(_) => activations += 1,
            LogMsg::SetStoreInfo(info) => {
                if info.info.store_id.kind() == rerun::StoreKind::Blueprint {
                    blueprint_msgs += 1;
                }
            }
        }
    }
    Decoded {
        entities,
        chunks,
        blueprint_msgs,
        activations,
    }
}

fn cubic(q0: f64, q1: f64, tf: f64) -> v1::Polynomial {
    v1::Polynomial {
        coeffs: vec![
            q0,
            0.0,
            3.0 * (q1 - q0) / (tf * tf),
            -2.0 * (q1 - q0) / (tf * tf * tf),
        ],
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recording_has_scene_arm_plots_and_events_on_sim_time() {
    let mut rig = Rig::new("bridge-rerun").await;
    let (rec, storage) = rerun::RecordingStreamBuilder::new("wmra_test")
        .memory()
        .expect("memory stream");
    let params = Params {
        every: 10,
        history_timeout: 0.2,
        ..Params::default()
    };
    let cfg = rig.config(params, None);
    let h = rig.start(cfg, Some(rec)).await;

    // The bridge joins a run at step 57; a goal is admitted there and planned.
    let (first, last) = (57u64, 163u64);
    let target_q = [1.0, 0.6, 0.9, 0.2];
    let goal = v1::Goal {
        header: Some(rig.dynamics.header()),
        id: 7,
        target: Some(wmra_proto::check::to_vec3([0.1, 0.3, 0.2])),
        ..Default::default()
    };
    let q0 = state(&rig, first).q;
    let admission = v1::Admission {
        header: Some(rig.plant.header()),
        step: first,
        t: first as f64 / 1000.0,
        q: q0.clone(),
        qd: vec![0.0; 4],
        goal: Some(goal),
    };
    rig.admission.put(&admission).await.expect("admission");
    let t0 = first as f64 / 1000.0;
    let plan = v1::PlanResult {
        header: Some(wmra_proto::header_in(
            "planner/default",
            rig.dynamics.header().epoch,
        )),
        goal_id: 7,
        step: first,
        outcome: Some(v1::plan_result::Outcome::Trajectory(v1::Trajectory {
            segments: vec![v1::Segment {
                t0,
                duration: 0.1,
                joints: (0..4).map(|i| cubic(q0[i], target_q[i], 0.1)).collect(),
            }],
            target_q: target_q.to_vec(),
        })),
        info: None,
    };
    for k in first..=last {
        let mut s = state(&rig, k);
        let tool = kinematics::tool_position(&Model::default(), &Vector4::from_column_slice(&s.q));
        s.tool = Some(wmra_proto::check::to_vec3([tool.x, tool.y, tool.z]));
        rig.put_state(&s).await;
        if k == first {
            rig.plan.put(&plan).await.expect("plan");
        }
        if k == 60 {
            let ev = v1::Event {
                header: Some(rig.plant.header()),
                severity: v1::Severity::Warn as i32,
                source: "plant".into(),
                code: "torque_timeout".into(),
                message: "no torque for step 60 after 1 s".into(),
                step: Some(60),
                t: Some(0.06),
                goal_id: 0,
            };
            rig.event.put(&ev).await.expect("event");
        }
        rig.put_torque(&torque(&rig, k)).await;
    }
    rig.finished(last, last as f64 / 1000.0).await;
    // The plant's Event that follows FINISHED still makes it into the recording.
    rig.event
        .put(&v1::Event {
            header: Some(rig.plant.header()),
            severity: v1::Severity::Info as i32,
            source: "plant".into(),
            code: "run_finished".into(),
            message: "goal reached, at rest".into(),
            step: Some(last),
            t: Some(last as f64 / 1000.0),
            goal_id: 0,
        })
        .await
        .expect("event");
    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert_eq!(summary.steps_written, last - first + 1);
    // 57 (first seen), 60, 70, ..., 160, and 163 (the last step).
    let want_steps: BTreeSet<i64> = std::iter::once(57)
        .chain((60..=160).step_by(10))
        .chain(std::iter::once(163))
        .collect();
    assert_eq!(
        summary.telemetry.steps,
        want_steps.len() as u64,
        "{summary:?}"
    );
    assert_eq!(summary.telemetry.plans, 1);
    assert_eq!(summary.telemetry.errors, 0);

    let msgs = storage.take();
    let d = decode(&msgs);
    let e = &d.entities;
    let names: Vec<&String> = e.keys().collect();

    // Blueprint: its own store and an activation command.
    assert!(d.blueprint_msgs > 0, "no blueprint");
    assert_eq!(d.activations, 1);

    // Static scene.
    for p in [
        paths::WORLD.to_string(),
        paths::FRAME0.to_string(),
        paths::TRACK.to_string(),
        format!("{}/seat", paths::WHEELCHAIR),
        format!("{}/backrest", paths::WHEELCHAIR),
        format!("{}/wheels", paths::WHEELCHAIR),
        format!("{}/geometry", paths::FRAMES[2]),
        format!("{}/geometry", paths::FRAMES[3]),
    ] {
        let ent = e
            .get(&p)
            .unwrap_or_else(|| panic!("{p} missing; have {names:?}"));
        assert!(
            ent.static_chunks > 0 && ent.temporal_rows == 0,
            "{p}: {ent:?}"
        );
    }
    assert!(e[paths::WORLD]
        .components
        .iter()
        .any(|c| c.contains("ViewCoordinates")));
    assert!(e[paths::TRACK].components.contains("LineStrips3D:strips"));
    assert!(e[&format!("{}/wheels", paths::WHEELCHAIR)]
        .components
        .contains("Cylinders3D:lengths"));
    let ws: Vec<&String> = e
        .keys()
        .filter(|k| k.starts_with(paths::WORKSPACE) && !k.ends_with("/description"))
        .collect();
    let maps = wmra_model::workspace::maps(&Model::default(), &Default::default());
    assert_eq!(ws.len(), maps.len(), "{ws:?}");
    for m in &maps {
        let ent = &e[&format!("{}/{}", paths::WORKSPACE, m.name)];
        assert!(ent.components.contains("Points3D:positions"));
        assert!(ent.static_chunks > 0);
    }

    // The arm: a transform per link frame at exactly the logged steps, on both timelines,
    // sim_time being the state's sim time (never the wall clock).
    for f in paths::FRAMES {
        let ent = e.get(f).unwrap_or_else(|| panic!("{f} missing"));
        assert!(
            ent.components.contains("Transform3D:translation"),
            "{f}: {ent:?}"
        );
        assert!(
            ent.components.contains("Transform3D:quaternion"),
            "{f}: {ent:?}"
        );
        assert_eq!(ent.steps, want_steps, "{f}");
        assert_eq!(ent.temporal_rows, want_steps.len(), "{f}");
        assert_eq!(
            ent.timelines,
            BTreeSet::from([SIM_TIME.to_string(), STEP.to_string()]),
            "{f}"
        );
        for (s, nanos) in &ent.sim_time_nanos {
            let want = wmra_bridge::telemetry::sim_nanos(*s as f64 / 1000.0);
            assert_eq!(*nanos, want, "{f} step {s}");
        }
    }
    // The tool transform is at the tool position of the state.
    let tool_chunks: Vec<&Chunk> = d
        .chunks
        .iter()
        .map(|(_, c)| c)
        .filter(|c| c.entity_path().to_string().trim_start_matches('/') == paths::FRAMES[4])
        .filter(|c| !c.is_static())
        .collect();
    let mut checked = 0;
    for c in tool_chunks {
        let steps = c.timelines()[&STEP.into()].times_raw().to_vec();
        let translations: Vec<Vec<rerun::components::Translation3D>> = c
            .iter_component::<rerun::components::Translation3D>(
                rerun::Transform3D::descriptor_translation().component,
            )
            .map(|v| v.to_vec())
            .collect();
        for (s, tr) in steps.iter().zip(translations) {
            let q = state(&rig, *s as u64).q;
            let p = kinematics::tool_position(&Model::default(), &Vector4::from_column_slice(&q));
            let got = tr[0].0;
            assert!((f64::from(got.x()) - p.x).abs() < 1e-6, "step {s}");
            assert!((f64::from(got.y()) - p.y).abs() < 1e-6, "step {s}");
            assert!((f64::from(got.z()) - p.z).abs() < 1e-6, "step {s}");
            checked += 1;
        }
    }
    assert_eq!(checked, want_steps.len());

    // Plots: every series at every logged step, values from the messages.
    for base in [
        paths::Q,
        paths::Q_REF,
        paths::QD,
        paths::QD_REF,
        paths::ERROR,
    ] {
        for j in wmra_model::JOINT_NAMES {
            let p = format!("{base}/{j}");
            let ent = e.get(&p).unwrap_or_else(|| panic!("{p} missing"));
            assert_eq!(ent.steps, want_steps, "{p}");
            assert!(ent.components.contains("Scalars:scalars"), "{p}");
            assert!(ent.components.contains("SeriesLines:names"), "{p}: styled");
        }
    }
    for base in [paths::TAU, paths::TAU_FF, paths::TAU_FB] {
        for j in paths::TAU_NAMES {
            assert_eq!(e[&format!("{base}/{j}")].steps, want_steps, "{base}/{j}");
        }
    }
    assert_eq!(e[&format!("{}/tool", paths::ERROR)].steps, want_steps);
    let theta1: Vec<(i64, f64)> = d
        .chunks
        .iter()
        .map(|(_, c)| c)
        .filter(|c| c.entity_path().to_string() == format!("/{}/theta1", paths::Q))
        .filter(|c| !c.is_static())
        .flat_map(|c| {
            let steps = c.timelines()[&STEP.into()].times_raw().to_vec();
            let vals: Vec<f64> = c
                .iter_component::<rerun::components::Scalar>(
                    rerun::Scalars::descriptor_scalars().component,
                )
                .map(|v| v[0].0 .0)
                .collect();
            steps.into_iter().zip(vals).collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(theta1.len(), want_steps.len());
    for (s, v) in theta1 {
        assert_eq!(
            v.to_bits(),
            state(&rig, s as u64).q[0].to_bits(),
            "step {s}"
        );
    }

    // Trail, goal marker and the planned path (logged at the admission step).
    let tail = &e[&format!("{}/tail", paths::TRAIL)];
    assert_eq!(tail.steps, want_steps);
    assert!(tail.components.contains("LineStrips3D:strips"));
    let path = e.get(paths::PLAN_PATH).expect("planned path");
    assert!(path.components.contains("LineStrips3D:strips"));
    assert_eq!(path.steps, BTreeSet::from([first as i64]));
    let goal = e.get(paths::GOAL).expect("goal marker");
    assert!(goal.components.contains("Points3D:positions"));
    let labels = e.get(paths::GOAL_LABELS).expect("goal labels");
    assert!(labels.components.contains("Points3D:labels"));
    // The paper's Fig. 8-10: plan, goal and tool path on each plane.
    for (plane, _) in paths::PLANES {
        for what in ["plan", "goal", "tool/tail"] {
            let p = format!("{}/{plane}/path/{what}", paths::PROJECTIONS);
            let ent = e.get(&p).unwrap_or_else(|| panic!("{p} missing"));
            assert!(!ent.steps.is_empty(), "{p}");
        }
    }
    assert_eq!(
        e[&format!("{}/xy/path/tool/tail", paths::PROJECTIONS)].steps,
        want_steps
    );

    // Events and clock changes as text logs.
    let ev = e
        .get(&format!("{}/plant", paths::EVENTS))
        .expect("plant events");
    assert!(ev.components.contains("TextLog:text"));
    assert!(ev.components.contains("TextLog:level"));
    assert!(ev.steps.contains(&60));
    assert!(
        ev.steps.contains(&(last as i64)),
        "run_finished after FINISHED"
    );
    let clock = e
        .get(&format!("{}/clock", paths::EVENTS))
        .expect("clock log");
    assert!(clock.steps.contains(&(last as i64)));

    // Late join: the static scene reaches the sink before the first step.
    let first_temporal = d
        .chunks
        .iter()
        .filter(|(_, c)| !c.is_static())
        .map(|(i, _)| *i)
        .min()
        .expect("temporal data");
    for p in [paths::TRACK, paths::WORLD, paths::FRAME0] {
        assert!(e[p].first_msg < first_temporal, "{p} after the first step");
    }
    // No wall-clock timeline anywhere.
    for (p, ent) in e {
        assert!(
            ent.timelines.iter().all(|t| t == SIM_TIME || t == STEP),
            "{p}: {:?}",
            ent.timelines
        );
    }
}
