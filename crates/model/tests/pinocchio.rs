//! Cross-check of the closed-form dynamics against Pinocchio (`tools/pinocchio_check.py`) on
//! the URDF export of the same model.
//!
//! Needs `python3` with `pinocchio` (`pip install -r tools/requirements.txt`). Without it the
//! test fails with that install hint; `WMRA_SKIP_PYTHON_CHECKS=1` skips it instead, saying so
//! loudly (see `common/python.rs`).

mod common;

use nalgebra::{Matrix4, Vector4};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use wmra_model::{dynamics, Model};

const STATES: usize = 200;
const TOL: f64 = 1e-8;

fn tools_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools")
}

fn vec4(v: &Value) -> Vector4<f64> {
    let a = v.as_array().expect("array");
    assert_eq!(a.len(), 4);
    Vector4::from_fn(|i, _| a[i].as_f64().expect("number"))
}

fn mat4(v: &Value) -> Matrix4<f64> {
    let rows = v.as_array().expect("rows");
    assert_eq!(rows.len(), 4);
    Matrix4::from_fn(|i, j| rows[i][j].as_f64().expect("number"))
}

fn rel_err<const R: usize, const C: usize>(
    ours: &nalgebra::SMatrix<f64, R, C>,
    theirs: &nalgebra::SMatrix<f64, R, C>,
) -> f64 {
    (ours - theirs).norm() / theirs.norm().max(1e-12)
}

/// Run Pinocchio on `states` of `model` and compare; returns the worst relative errors
/// (M, V, G, tau).
fn check(name: &str, model: &Model, seed: u64) -> [f64; 4] {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("pinocchio-{name}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let urdf = dir.join("wmra.urdf");
    std::fs::write(
        &urdf,
        wmra_model::urdf::to_urdf(&wmra_model::chain::Chain::straight(model.clone()), None)
            .expect("the straight track has a URDF"),
    )
    .expect("write URDF");

    let mut rng = common::rng(seed);
    let states: Vec<_> = (0..STATES)
        .map(|_| common::random_state(&mut rng))
        .collect();
    let g = model.gravity();
    let input = json!({
        "urdf": urdf.to_str().expect("utf-8 path"),
        "gravity": [g.x, g.y, g.z],
        "states": states.iter().map(|(q, qd, qdd)| json!({
            "q": q.as_slice(), "qd": qd.as_slice(), "qdd": qdd.as_slice(),
        })).collect::<Vec<_>>(),
    });
    let input_path = dir.join("input.json");
    let output_path = dir.join("output.json");
    std::fs::write(&input_path, input.to_string()).expect("write input");
    let out = Command::new("python3")
        .arg(tools_dir().join("pinocchio_check.py"))
        .arg(&input_path)
        .arg(&output_path)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "pinocchio_check.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&output_path).expect("read output");
    let result: Value = serde_json::from_str(&text).expect("JSON output");
    let results = result["results"].as_array().expect("results");
    assert_eq!(results.len(), STATES);

    let mut worst = [0.0_f64; 4];
    for ((q, qd, qdd), r) in states.iter().zip(results) {
        let t = dynamics::terms(model, q, qd);
        let tau = dynamics::inverse_dynamics(model, q, qd, qdd);
        let errs = [
            rel_err(&t.mass_matrix, &mat4(&r["M"])),
            rel_err(&t.velocity, &vec4(&r["V"])),
            rel_err(&t.gravity, &vec4(&r["G"])),
            rel_err(&tau, &vec4(&r["tau"])),
        ];
        for (w, e) in worst.iter_mut().zip(errs) {
            *w = w.max(e);
        }
        for (what, e) in ["M", "V", "G", "tau"].iter().zip(errs) {
            assert!(
                e < TOL,
                "{name}: {what} differs from Pinocchio by {e:e} (relative) at q={q:?}, qd={qd:?}"
            );
        }
    }
    println!(
        "{name}: worst relative difference to Pinocchio {}: M {:.1e}, V {:.1e}, G {:.1e}, tau {:.1e}",
        result["pinocchio_version"], worst[0], worst[1], worst[2], worst[3]
    );
    worst
}

#[test]
fn closed_form_dynamics_agree_with_pinocchio() {
    if !common::python::require_module("pinocchio", "Pinocchio cross-check") {
        return;
    }
    check("default", &Model::default(), 1);
    check("payload", &common::payload_model(), 2);
    // Random bodies (rotated inertias), a payload and a tilted gravity vector.
    check("random", &common::random_model(3, true), 3);
    // No limits: the URDF's angles become `continuous` joints (Pinocchio's nq = 2, cos/sin).
    check(
        "unlimited",
        &common::random_model(4, false).without_limits(),
        4,
    );
}
