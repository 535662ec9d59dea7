//! A 4-DOF run of the straight-track model publishes and writes the bytes of the 4-DOF plant:
//! every Admission, JointState, torque refusal, checkpoint, physics fingerprint and
//! StateHistory reply of two scripted runs of the clock (default parameters; a given start,
//! sub-steps and end stops, the track's end stop engaged), hashed and compared with pinned
//! hashes. The pinned hashes are those of the `Model` and `Vector4` clock
//! (`services/plant/src` at 3f59ae8, built against the chain's API with two edits: `validate`
//! taking the kit's `&Chain` and reading `.model()`, and `valid::torque_command(cmd, 4)` read
//! back into a `Vector4`) running this same script.

use wmra_bus::ServiceParams;
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_plant::clock::{Clock, TorqueVerdict};
use wmra_plant::history::History;
use wmra_plant::Params;
use wmra_proto::v1;

fn model() -> Chain {
    Chain::default()
}
fn mk_tau(a: [f64; 4]) -> Vector5<f64> {
    Vector5::new(a[0], a[1], a[2], a[3], 0.0)
}
fn history(cap: usize) -> History {
    History::new(cap, 4)
}
fn physics(p: &Params) -> String {
    wmra_plant::checkpoint::physics(&model(), p)
}

// ---- the script, verbatim as run on the `Vector4` clock that pinned the hashes ----
// The same text runs on the `Vector4` clock and on the chain's: every byte the plant publishes or
// writes over a scripted 4-DOF run of its clock. Needs in scope: `Clock`, `TorqueVerdict`,
// `Params`, `model()`, `mk_tau([f64; 4])`, `history(cap)`, `physics(&params)`.

fn goal(id: u64, start: Option<f64>) -> v1::Goal {
    v1::Goal {
        start_time: start,
        ..wmra_testkit::goal("client", id, [0.2, 0.25, 0.15])
    }
}

fn put(out: &mut Vec<u8>, tag: &str, bytes: &[u8]) {
    out.extend_from_slice(tag.as_bytes());
    out.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
    out.extend_from_slice(bytes);
}

/// The transcript of a scripted run of `steps` steps with `params`.
fn transcript(params: Params, steps: u64) -> Vec<u8> {
    let mut out = Vec::new();
    let header = wmra_proto::header_in("plant/main", 5);
    put(&mut out, "physics", physics(&params).as_bytes());
    let mut c = Clock::new(model(), params.clone(), 5);
    let mut h = history(100_000);
    c.admit(&goal(1, Some(0.0))).expect("admitted");
    let mut saved = None;
    for k in 0..steps {
        if k == 40 {
            c.admit(&goal(2, Some(0.05))).expect("admitted");
        }
        for (planner, a) in c.admission_messages(&header) {
            put(
                &mut out,
                &format!("admission/{planner}"),
                &prost::Message::encode_to_vec(&a),
            );
        }
        let msg = c.state_message(header.clone());
        h.on_state(&msg);
        put(&mut out, "state", &prost::Message::encode_to_vec(&msg));
        let hold = c.hold_torque();
        // A push along the track for a while (into its end stop), then back; the arm nudged.
        let push = if k < steps / 2 { 40.0 } else { -40.0 };
        let tau = hold + mk_tau([0.02 * (k as f64 * 0.01).sin(), -0.03, 0.01, push]);
        let mut cmd = v1::TorqueCommand {
            header: Some(wmra_proto::header_in("dynamics/main", 5)),
            step: k,
            tau: tau.iter().take(4).copied().collect(),
            latest_goal_id: if k >= 40 { 2 } else { 1 },
            reference_done: k + 10 >= steps,
            ..Default::default()
        };
        match k % 97 {
            3 => cmd.tau[1] = 1e6,
            5 => cmd.tau[2] = f64::NAN,
            7 => cmd.step = k + 1,
            _ => {}
        }
        let applied = match c.check_torque(&cmd) {
            TorqueVerdict::Accept(t) => t,
            TorqueVerdict::Ignore => {
                put(&mut out, "ignored", b"");
                hold
            }
            TorqueVerdict::Refuse(reason, hold) => {
                put(&mut out, "refused", reason.as_bytes());
                hold
            }
        };
        h.on_torque(k, &applied);
        if let Some((ok, why)) = c.finished() {
            put(
                &mut out,
                if ok { "finished" } else { "failed" },
                why.as_bytes(),
            );
        }
        if k % 250 == 0 {
            let cp = c.checkpoint("r");
            let text = serde_json::to_string(&cp).expect("json");
            put(&mut out, "checkpoint", text.as_bytes());
            if k == 250 {
                saved = Some(cp);
            }
        }
        c.advance(&applied).expect("step");
    }
    let msg = c.state_message(header.clone());
    put(&mut out, "state", &prost::Message::encode_to_vec(&msg));
    for r in h.replies(&header, 0) {
        put(&mut out, "history", &prost::Message::encode_to_vec(&r));
    }
    // A clock resumed from the checkpoint of step 250 writes the same checkpoint again.
    if let Some(cp) = saved {
        let b = Clock::resume(model(), params, &cp).expect("resumes");
        let text = serde_json::to_string(&b.checkpoint("r")).expect("json");
        put(&mut out, "resumed", text.as_bytes());
    }
    out
}

/// FNV-1a, 64 bits.
fn fnv(bytes: &[u8]) -> u64 {
    let mut x: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        x ^= u64::from(*b);
        x = x.wrapping_mul(0x0000_0100_0000_01b3);
    }
    x
}

/// The scenarios: default parameters; and a given start, sub-steps and end stops.
fn scenarios() -> Vec<(&'static str, Params, u64)> {
    let custom = Params {
        substeps: 3,
        dt: 0.002,
        hold_deceleration: 5.0,
        ..Params::parse(
            "initial_q = [1.2, 0.6, 1.4, 0.05]\n\
             initial_qd = [0.1, -0.05, 0.02, 0.01]\n\
             end_stop_stiffness = [2000.0, 2000.0, 2000.0, 20000.0]\n\
             end_stop_damping = [5.0, 5.0, 5.0, 80.0]",
        )
        .expect("parses")
    };
    vec![
        ("default", Params::default(), 1500),
        ("custom", custom, 1200),
    ]
}
// ---- end of the script ----

/// `(scenario, bytes, FNV-1a)` of the `Vector4` clock: the pinned hashes.
const BEFORE: [(&str, usize, u64); 2] = [
    ("default", 628_115, 0xf079_7266_44d4_798d),
    ("custom", 503_370, 0x7079_8c31_d42d_a130),
];

#[test]
fn a_four_dof_run_publishes_the_bytes_it_did_before_the_chain() {
    for ((name, p, n), (want_name, want_len, want_hash)) in scenarios().into_iter().zip(BEFORE) {
        assert_eq!(name, want_name);
        p.validate(&model()).expect("valid");
        let t = transcript(p, n);
        if let Ok(dir) = std::env::var("WMRA_PLANT_TRANSCRIPT_DIR") {
            std::fs::write(format!("{dir}/{name}.bin"), &t).expect("write transcript");
        }
        assert_eq!(
            (t.len(), fnv(&t)),
            (want_len, want_hash),
            "{name}: the 4-DOF transcript changed (set WMRA_PLANT_TRANSCRIPT_DIR to dump it)"
        );
    }
}

#[test]
fn the_script_drives_the_carriage_into_its_end_stop() {
    // The transcript covers the end stops: the push along the track takes y_b past its limit.
    for (name, p, n) in scenarios() {
        let chain = model();
        let top = chain.position_limits()[3].max;
        let mut c = Clock::new(chain, p, 5);
        let mut beyond = false;
        for k in 0..n / 2 {
            let tau = c.hold_torque() + mk_tau([0.0, 0.0, 0.0, 40.0]);
            c.advance(&tau).expect("step");
            beyond |= c.state().q[3] > top;
            assert_eq!(c.state().q[4], 0.0, "{name}: slot 4 stays 0 at step {k}");
        }
        assert!(beyond, "{name}: y_b never passed {top}");
    }
}

#[test]
fn a_checkpoint_of_the_pre_chain_plant_resumes() {
    // Written by the `Vector4` clock: the "default" script's checkpoint at step 250.
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pre-chain.plant.json");
    let text = std::fs::read_to_string(&path).expect("fixture");
    let cp = wmra_plant::Checkpoint::read(&path)
        .expect("parses")
        .expect("there");
    let p = Params::default();
    cp.check(&path, "r", &physics(&p), Some(5))
        .expect("the physics fingerprint of the `Vector4` clock's checkpoint");
    let c = Clock::resume(model(), p, &cp).expect("resumes");
    assert_eq!(c.step(), 250);
    assert_eq!(
        serde_json::to_string(&c.checkpoint("r")).expect("json"),
        text,
        "the resumed clock writes the same file"
    );
}
