//! The URDF export loads in MuJoCo and MuJoCo's dynamics of it agree with ours: mass matrix,
//! bias forces (C qd + G) and forward dynamics, on seeded random states.
//!
//! Needs `python3` with `mujoco` (`pip install -r tools/requirements.txt`). Without it the
//! test fails with that install hint; `WMRA_SKIP_PYTHON_CHECKS=1` skips it instead, saying so
//! loudly (the policy is shared with the Pinocchio check: `crates/model/tests/common/python.rs`).

mod common;
#[path = "../crates/model/tests/common/python.rs"]
mod python;

use std::process::Command;

use serde_json::{json, Value};
use wmra_model::{dynamics, Matrix4, Model, Vector4};

const TOL: f64 = 1e-8;

fn v4(v: &Value) -> Vector4<f64> {
    Vector4::from_fn(|i, _| v[i].as_f64().expect("number"))
}

fn check(name: &str, model: &Model) {
    let dir = common::scratch(&format!("mujoco-{name}"));
    let urdf = dir.join("wmra.urdf");
    let chain = wmra_model::chain::Chain::straight(model.clone());
    std::fs::write(
        &urdf,
        wmra_model::urdf::to_urdf(&chain, None).expect("the straight track has a URDF"),
    )
    .expect("write");
    let four = |v: &wmra_model::Vector5<f64>| Vector4::new(v[0], v[1], v[2], v[3]);
    let states: Vec<_> = wmra_harness::bench::random_states(&chain, 200, 11)
        .iter()
        .map(|(q, qd, u)| (four(q), four(qd), four(u)))
        .collect();
    let spec = json!({
        "urdf": urdf,
        "states": states.iter().map(|(q, qd, tau)| json!({
            "q": q.as_slice(), "qd": qd.as_slice(), "tau": tau.as_slice()
        })).collect::<Vec<_>>(),
    });
    let input = dir.join("in.json");
    std::fs::write(&input, spec.to_string()).expect("write");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/mujoco_check.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&input)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let res: Value = serde_json::from_slice(&out.stdout).expect("json");
    let mut worst = [0.0f64; 3];
    for ((q, qd, tau), r) in states
        .iter()
        .zip(res["results"].as_array().expect("results"))
    {
        let m_mj = Matrix4::from_fn(|i, j| r["M"][i][j].as_f64().expect("number"));
        let t = dynamics::terms(model, q, qd);
        let bias = t.velocity + t.gravity;
        let qdd = dynamics::forward_dynamics(model, q, qd, tau).expect("forward dynamics");
        let errs = [
            (t.mass_matrix - m_mj).norm() / m_mj.norm(),
            (bias - v4(&r["bias"])).norm() / v4(&r["bias"]).norm().max(1e-12),
            (qdd - v4(&r["qacc"])).norm() / v4(&r["qacc"]).norm().max(1e-12),
        ];
        for (w, e) in worst.iter_mut().zip(errs) {
            *w = w.max(e);
        }
    }
    eprintln!(
        "MuJoCo {} ({name}): worst relative error M {:.1e}, C qd + G {:.1e}, forward dynamics {:.1e}",
        res["mujoco_version"], worst[0], worst[1], worst[2]
    );
    assert!(
        worst.iter().all(|e| *e < TOL),
        "{name}: {worst:?} (tolerance {TOL})"
    );
}

#[test]
fn mujoco_loads_the_urdf_and_agrees_with_our_dynamics() {
    if !python::require_module("mujoco", "MuJoCo cross-check") {
        return;
    }
    check("default", &Model::default());
    let mut p = wmra_model::ModelParams::default();
    p.bodies.payload = Some(wmra_model::RigidBody::solid_box(
        0.2,
        [0.01, 0.0, 0.02],
        [0.05, 0.04, 0.06],
    ));
    check("payload", &Model::new(p).expect("valid"));
}
