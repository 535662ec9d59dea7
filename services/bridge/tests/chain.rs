//! The bridge on the chain (track and rail), with the example model files: the track round the
//! chair (`examples/models/around-chair.toml`, 4 DOF, `s` the arc length) and the same with the
//! rail (`around-chair-rail.toml`, 5 DOF, `z_b`). A 5-DOF run over loopback Zenoh records 5-entry
//! vectors that parse back bit for bit and streams the rail's frames and series to Rerun; the
//! static scene draws every piece of the track, and the rail only where there is one.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::*;
use rerun::log::{Chunk, LogMsg};
use wmra_bridge::{paths, scene, Params, Telemetry, STEP};
use wmra_model::chain::{Chain, S, Z_B};
use wmra_model::track::Piece;
use wmra_model::Vector5;
use wmra_proto::v1;

fn model(name: &str) -> Chain {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/models")
        .join(name);
    Chain::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The recording's chunks (not the blueprint's) by entity path, without the leading `/`.
fn chunks(msgs: &[LogMsg]) -> BTreeMap<String, Vec<Chunk>> {
    let mut out: BTreeMap<String, Vec<Chunk>> = BTreeMap::new();
    for m in msgs {
        if let LogMsg::ArrowMsg(store, arrow) = m {
            if store.kind() == rerun::StoreKind::Blueprint {
                continue;
            }
            let c = Chunk::from_arrow_msg(arrow).expect("chunk decodes");
            let path = c.entity_path().to_string();
            out.entry(path.trim_start_matches('/').to_string())
                .or_default()
                .push(c);
        }
    }
    out
}

/// The points of the (one) static line strip of an entity.
fn strip(e: &BTreeMap<String, Vec<Chunk>>, path: &str) -> Vec<[f32; 3]> {
    let cs = e.get(path).unwrap_or_else(|| panic!("{path} missing"));
    let strips: Vec<rerun::components::LineStrip3D> = cs
        .iter()
        .filter(|c| c.is_static())
        .flat_map(|c| {
            c.iter_component::<rerun::components::LineStrip3D>(
                rerun::LineStrips3D::descriptor_strips().component,
            )
            .flat_map(|v| v.to_vec())
            .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(strips.len(), 1, "{path}: one strip");
    strips[0].0.iter().map(|p| [p.x(), p.y(), p.z()]).collect()
}

/// Logged translations of an entity's Transform3D, by step.
fn translations(e: &BTreeMap<String, Vec<Chunk>>, path: &str) -> BTreeMap<i64, [f32; 3]> {
    let mut out = BTreeMap::new();
    for c in e.get(path).unwrap_or_else(|| panic!("{path} missing")) {
        if c.is_static() {
            continue;
        }
        let steps = c.timelines()[&STEP.into()].times_raw().to_vec();
        let tr: Vec<Vec<rerun::components::Translation3D>> = c
            .iter_component::<rerun::components::Translation3D>(
                rerun::Transform3D::descriptor_translation().component,
            )
            .map(|v| v.to_vec())
            .collect();
        for (s, t) in steps.iter().zip(tr) {
            let v = t[0].0;
            out.insert(*s, [v.x(), v.y(), v.z()]);
        }
    }
    out
}

/// Steps at which an entity has temporal data.
fn steps(e: &BTreeMap<String, Vec<Chunk>>, path: &str) -> BTreeSet<i64> {
    e.get(path)
        .unwrap_or_else(|| panic!("{path} missing"))
        .iter()
        .filter(|c| !c.is_static())
        .flat_map(|c| c.timelines()[&STEP.into()].times_raw().to_vec())
        .collect()
}

fn close(a: [f32; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|i| (f64::from(a[i]) - b[i]).abs() <= tol)
}

/// The static scene of `chain` (without the workspace sets), decoded.
fn static_scene(chain: &Chain) -> BTreeMap<String, Vec<Chunk>> {
    let (rec, storage) = rerun::RecordingStreamBuilder::new("wmra_test")
        .memory()
        .expect("memory stream");
    scene::log_static(&rec, chain, false).expect("logs");
    rec.flush_blocking().expect("flush");
    chunks(&storage.take())
}

#[test]
fn the_track_strip_has_every_piece_and_the_rail_only_with_the_rail() {
    let chain = model("around-chair.toml");
    assert_eq!(chain.dof(), 4);
    let e = static_scene(&chain);
    let pts = strip(&e, paths::TRACK);
    assert!(pts.iter().all(|p| p[2] == 0.0), "at the track's height");
    assert!(close(pts[0], [0.0, 0.0, 0.0], 1e-6), "{:?}", pts[0]);
    assert!(
        close(pts[pts.len() - 1], [-0.5, 0.0, 0.0], 1e-6),
        "ends at the left armrest's rear end: {:?}",
        pts[pts.len() - 1]
    );
    // Every piece: its ends, and an arc's middle, are vertices of the strip.
    let pieces = chain.track().pieces();
    assert_eq!(pieces.len(), 5);
    let has = |x: f64, y: f64| pts.iter().any(|p| close(*p, [x, y, 0.0], 1e-6));
    for (i, piece) in pieces.iter().enumerate() {
        let mut at = vec![piece.s0(), piece.s0() + piece.length()];
        if matches!(piece, Piece::Arc { .. }) {
            at.push(piece.s0() + 0.5 * piece.length());
        }
        for s in at {
            let p = piece.at(s).p;
            assert!(has(p.x, p.y), "piece {i} at s = {s}: ({}, {})", p.x, p.y);
        }
    }
    assert!(has(-0.1 + 0.1 * 0.5f64.sqrt(), 0.54 + 0.1 * 0.5f64.sqrt()));
    // Every vertex lies on the track (within a chord's sag of a dense sampling).
    let dense: Vec<_> = (0..=20_000)
        .map(|k| {
            chain
                .track_point(chain.track().length() * k as f64 / 20_000.0)
                .p
        })
        .collect();
    for p in &pts {
        let d = dense
            .iter()
            .map(|q| (f64::from(p[0]) - q.x).hypot(f64::from(p[1]) - q.y))
            .fold(f64::INFINITY, f64::min);
        assert!(d < 1e-4, "{p:?} is {d} m off the track");
    }
    // No rail: the carriage block under frame B, nothing of a rail.
    assert!(e.contains_key(&format!("{}/geometry", paths::FRAMES[0])));
    assert!(
        !e.keys()
            .any(|k| k.starts_with(paths::RAIL) || k == paths::SLIDER),
        "no rail entities: {:?}",
        e.keys().collect::<Vec<_>>()
    );

    // With the rail: the rail under frame C over z_b's range, the carriage with it, the
    // slider under frame B.
    let rail = model("around-chair-rail.toml");
    assert_eq!(rail.dof(), 5);
    let e = static_scene(&rail);
    assert_eq!(strip(&e, paths::TRACK), pts, "the same track");
    let r = strip(&e, &format!("{}/geometry", paths::RAIL));
    assert_eq!(r, vec![[0.0, 0.0, -0.5], [0.0, 0.0, 0.3]]);
    assert!(e.contains_key(&format!("{}/carriage", paths::RAIL)));
    assert!(e.contains_key(paths::SLIDER));
    assert!(!e.contains_key(&format!("{}/geometry", paths::FRAMES[0])));

    // The straight chain: the line along y over y_b's range, no rail.
    let straight = Chain::default();
    let e = static_scene(&straight);
    let y = straight.model().limits().position[wmra_model::Y_B];
    assert_eq!(
        strip(&e, paths::TRACK),
        vec![[0.0, y.min as f32, 0.0], [0.0, y.max as f32, 0.0]]
    );
    assert!(!e
        .keys()
        .any(|k| k.starts_with(paths::RAIL) || k == paths::SLIDER));
}

#[test]
fn the_chains_workspace_sample_replaces_the_straight_maps() {
    let chain = model("around-chair-rail.toml");
    let pts = scene::chain_workspace_points(&chain);
    assert!(!pts.is_empty());
    // Each point is the tool somewhere on the chain: within the reach of the track and rail.
    let g = chain.model().geometry();
    let r = g.a2 + g.a3 + 1e-6;
    for p in &pts {
        let z = f64::from(p[2]);
        assert!(z <= g.d1 + 0.3 + r && z >= g.d1 - 0.5 - r, "{p:?}");
    }
    // Some reach beyond the straight track (round the front of the seat).
    assert!(pts.iter().any(|p| p[0] < -0.5 - 0.1));
}

#[test]
fn a_curved_track_turns_the_carriage_and_names_s() {
    let chain = model("around-chair.toml");
    let (rec, storage) = rerun::RecordingStreamBuilder::new("wmra_test")
        .memory()
        .expect("memory stream");
    let params = Params {
        workspace: false,
        ..Params::default()
    };
    let mut tel = Telemetry::new(rec, chain.clone(), params.telemetry());
    tel.start();
    let len = chain.track().length();
    let qs: Vec<Vector5<f64>> = (0..=10)
        .map(|k| Vector5::new(1.0, 0.6, 0.9, len * k as f64 / 10.0, 0.0))
        .collect();
    for (k, q) in qs.iter().enumerate() {
        let j = wmra_bridge::Joints::new(q, 4);
        let r = wmra_bridge::StepRecord {
            state: wmra_bridge::StateRec {
                step: k as u64,
                t: k as f64 * 0.01,
                q: j,
                qd: j,
                tool: None,
            },
            torque: wmra_bridge::TorqueRec {
                step: k as u64,
                tau: j,
                feedforward: None,
                feedback: None,
                q_ref: Some(j),
                qd_ref: None,
                goal_id: 1,
            },
        };
        tel.log_step(&r).expect("step");
    }
    tel.flush();
    drop(tel);
    let e = chunks(&storage.take());
    // The carriage (frame B) at the track point, the tool where the chain puts it.
    let carriage = translations(&e, paths::FRAMES[0]);
    let tool = translations(&e, paths::FRAMES[4]);
    for (k, q) in qs.iter().enumerate() {
        let p = chain.track_point(q[S]).p;
        assert!(
            close(carriage[&(k as i64)], [p.x, p.y, 0.0], 1e-6),
            "step {k}"
        );
        let t = chain.tool_position(q);
        assert!(close(tool[&(k as i64)], [t.x, t.y, t.z], 1e-6), "step {k}");
    }
    // The 4th coordinate is `s` in the plots; no `y_b`, no rail.
    for base in [paths::Q, paths::QD, paths::Q_REF, paths::ERROR] {
        assert_eq!(steps(&e, &format!("{base}/s")).len(), qs.len(), "{base}/s");
        assert!(!e.contains_key(&format!("{base}/y_b")), "{base}/y_b");
        assert!(!e.contains_key(&format!("{base}/z_b")), "{base}/z_b");
    }
    assert!(e.contains_key(&format!("{}/F4", paths::TAU)));
    assert!(!e.contains_key(&format!("{}/F5", paths::TAU)));
    assert!(!e.contains_key(paths::RAIL));
}

/// A 5-DOF state on the rail chain: moving along the track through its first corner and up
/// the rail, numbers exact in binary where they are checked as text.
fn state5(rig: &Rig, chain: &Chain, step: u64) -> v1::JointState {
    let k = step as f64;
    let q = [0.5 + k / 16.0, 0.25, 1.0, 0.5 + k / 64.0, -0.25 + k / 128.0];
    let tool = chain.tool_position(&Vector5::from(q));
    v1::JointState {
        header: Some(rig.plant.header()),
        step,
        t: k / 1000.0,
        q: q.to_vec(),
        qd: vec![0.0, -0.0, 1e-300, std::f64::consts::PI, 0.1 + 0.2],
        tool: Some(wmra_proto::check::to_vec3([tool.x, tool.y, tool.z])),
        admitted_goals: vec![],
        applied_tau: if step == 0 {
            Vec::new()
        } else {
            tau5(step - 1)
        },
        latest_goal: None,
    }
}

fn tau5(step: u64) -> Vec<f64> {
    vec![step as f64, 0.1 + 0.2, -1.5e-17, 9.81, 12.5]
}

fn torque5(rig: &Rig, step: u64) -> v1::TorqueCommand {
    let k = step as f64;
    v1::TorqueCommand {
        header: Some(rig.dynamics.header()),
        step,
        tau: tau5(step),
        feedforward: vec![1.0, 0.0, 0.0, 9.0, 12.0],
        feedback: vec![-1.0, 0.30000000000000004, -1.5e-17, 0.81, 0.5],
        q_ref: vec![
            0.5 + k / 16.0 + 0.01,
            0.25,
            1.0,
            0.5 + k / 64.0,
            -0.25 + k / 128.0,
        ],
        qd_ref: vec![0.0; 5],
        goal_id: 1,
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_5dof_run_on_the_rail_records_5_entries_and_draws_the_rail() {
    let chain = model("around-chair-rail.toml");
    let mut rig = Rig::new("bridge-rail").await;
    let tmp_path = TempFile::new("rail.jsonl");
    let path = tmp_path.path();
    let (rec, storage) = rerun::RecordingStreamBuilder::new("wmra_test")
        .memory()
        .expect("memory stream");
    let params = Params {
        every: 1,
        workspace: false,
        history_timeout: 0.2,
        ..Params::default()
    };
    let mut cfg = rig.config(params, Some(path.clone()));
    cfg.model = chain.clone();
    let h = rig.start(cfg, Some(rec)).await;

    let last = 20u64;
    // A plan of 5 polynomials, drawn through the chain.
    let target = [1.0, 0.6, 0.9, 0.7, 0.1];
    let q0 = state5(&rig, &chain, 0).q;
    let plan = v1::PlanResult {
        header: Some(wmra_proto::header_in(
            "planner/default",
            rig.dynamics.header().epoch,
        )),
        goal_id: 1,
        step: 0,
        outcome: Some(v1::plan_result::Outcome::Trajectory(v1::Trajectory {
            segments: vec![v1::Segment {
                t0: 0.0,
                duration: 0.02,
                joints: (0..5)
                    .map(|i| v1::Polynomial {
                        coeffs: vec![q0[i], (target[i] - q0[i]) / 0.02],
                    })
                    .collect(),
            }],
            target_q: target.to_vec(),
        })),
        info: None,
    };
    for k in 0..=last {
        rig.put_state(&state5(&rig, &chain, k)).await;
        if k == 0 {
            rig.plan.put(&plan).await.expect("plan");
        }
        rig.put_torque(&torque5(&rig, k)).await;
    }
    // A 4-entry state is not a state of this model: refused, never recorded.
    let mut short = state5(&rig, &chain, last + 5);
    short.q.pop();
    short.qd.pop();
    short.applied_tau.clear();
    rig.put_state(&short).await;
    rig.finished(last, last as f64 / 1000.0).await;
    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert!(summary.finished && summary.success, "{summary:?}");
    assert_eq!(summary.steps_written, last + 1);
    assert_eq!(summary.incomplete, None);
    assert_eq!(summary.refused, 1, "{summary:?}");

    // The record: 5 entries per vector, exact text, bit-exact round trip.
    let text = std::fs::read_to_string(&path).expect("read");
    let first = text.lines().next().expect("a line");
    assert_eq!(
        first,
        r#"{"step":0,"t":0.0,"q":[0.5,0.25,1.0,0.5,-0.25],"qd":[0.0,-0.0,1e-300,3.141592653589793,0.30000000000000004],"tau":[0.0,0.30000000000000004,-1.5e-17,9.81,12.5]}"#
    );
    let lines = wmra_bridge::parse_lines(&text).expect("parses");
    assert_eq!(lines.len() as u64, last + 1);
    for l in &lines {
        assert_eq!(l.dof(), 5);
        let s = state5(&rig, &chain, l.step);
        let want: Vec<u64> =
            s.q.iter()
                .chain(&s.qd)
                .chain(&tau5(l.step))
                .map(|x| x.to_bits())
                .collect();
        let got: Vec<u64> =
            l.q.iter()
                .chain(&l.qd)
                .chain(&l.tau)
                .map(|x| x.to_bits())
                .collect();
        assert_eq!(got, want, "step {}", l.step);
        assert_eq!(l.t.to_bits(), s.t.to_bits());
    }

    // Rerun: the arm rides the track and the rail; the rail's frame C stands on the track.
    let e = chunks(&storage.take());
    let all: BTreeSet<i64> = (0..=last as i64).collect();
    let base = translations(&e, paths::FRAMES[0]);
    let rail = translations(&e, paths::RAIL);
    let tool = translations(&e, paths::FRAMES[4]);
    for k in 0..=last {
        let s = state5(&rig, &chain, k);
        let q = Vector5::from_column_slice(&s.q);
        let p = chain.track_point(q[S]).p;
        assert!(close(rail[&(k as i64)], [p.x, p.y, 0.0], 1e-6), "step {k}");
        assert!(
            close(base[&(k as i64)], [p.x, p.y, q[Z_B]], 1e-6),
            "step {k}: frame B at z_b"
        );
        let t = chain.tool_position(&q);
        assert!(close(tool[&(k as i64)], [t.x, t.y, t.z], 1e-6), "step {k}");
    }
    assert_eq!(steps(&e, paths::RAIL), all);
    // The z_b series (position, rate, reference, error) and the rail's force F5.
    for p in [
        format!("{}/z_b", paths::Q),
        format!("{}/z_b", paths::QD),
        format!("{}/z_b", paths::Q_REF),
        format!("{}/z_b", paths::ERROR),
        format!("{}/s", paths::Q),
        format!("{}/F5", paths::TAU),
        format!("{}/F5", paths::TAU_FF),
        format!("{}/F5", paths::TAU_FB),
        format!("{}/tool", paths::ERROR),
    ] {
        assert_eq!(steps(&e, &p), all, "{p}");
    }
    assert!(!e.contains_key(&format!("{}/y_b", paths::Q)));
    // The plan is drawn through the chain: it ends at the tool of its target.
    let path_pts = {
        let cs = &e[paths::PLAN_PATH];
        let strips: Vec<rerun::components::LineStrip3D> = cs
            .iter()
            .flat_map(|c| {
                c.iter_component::<rerun::components::LineStrip3D>(
                    rerun::LineStrips3D::descriptor_strips().component,
                )
                .flat_map(|v| v.to_vec())
                .collect::<Vec<_>>()
            })
            .collect();
        strips[0].0.clone()
    };
    let end = path_pts.last().expect("points");
    let want = chain.tool_position(&Vector5::from(target));
    assert!(close(
        [end.x(), end.y(), end.z()],
        [want.x, want.y, want.z],
        1e-6
    ));
}
