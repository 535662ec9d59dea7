//! What a user sees in the real Rerun viewer: `wmra run --save` records the paper's
//! style of motion, `tools/viewer_check.py` renders it with the viewer of `rerun-sdk==0.36.3`
//! (headless, software Vulkan in CI) at the last step, with the recording's own default
//! blueprint, and measures the screenshots: the arm's pixels must survive in the full scene
//! (nothing covers or tints them), the arm must stand at least a fifth of the 3D view high,
//! and no legend box may cover more than 15 % of its plot. A second run with the workspace
//! clouds switched on (`show_workspace = true`) is rendered too. The screenshots stay in the
//! folder the test prints (CI keeps them as artefacts).
//!
//! Needs python3 with rerun-sdk, numpy and pillow (`pip install -r tools/requirements.txt`)
//! and a Vulkan driver (`mesa-vulkan-drivers`, see `.ci/run`): without them the test fails
//! with the hint; `WMRA_SKIP_PYTHON_CHECKS=1` skips it, saying so.

mod common;

#[path = "../crates/model/tests/common/python.rs"]
mod python;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::wmra;

/// The goal of the checked run.
const GOAL: &str = "0.251,0.645,0.175";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Where the screenshots stay: `$CARGO_TARGET_DIR/viewer-screenshots` (or `target/...`).
fn artefacts() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("target"));
    let dir = target.join("viewer-screenshots");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("screenshot dir");
    dir
}

fn record(rrd: &Path, extra: &[&str]) {
    let out = wmra()
        .args(["run", "--goal", GOAL, "--duration", "3", "--save"])
        .arg(rrd)
        .args(extra)
        .output()
        .expect("wmra run");
    assert!(
        out.status.success(),
        "wmra run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Run the checker on `rrd`; returns its JSON report, panics with its verdict on a failure.
fn check(rrd: &Path, out: &Path, extra: &[&str]) -> String {
    let o = Command::new("python3")
        .arg(repo().join("tools/viewer_check.py"))
        .arg(rrd)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("python3 tools/viewer_check.py");
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{stdout}");
    assert!(
        o.status.success(),
        "viewer check of {} failed (exit {:?}; screenshots in {}):\n{}\n{stdout}",
        rrd.display(),
        o.status.code(),
        out.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

#[test]
fn the_default_layout_shows_the_arm_and_legible_plots() {
    if !python::require_module(
        "rerun, numpy, PIL",
        "the screenshot check with the real Rerun viewer",
    ) {
        return;
    }
    let dir = artefacts();
    println!("screenshots: {}", dir.display());

    let rrd = dir.join("run.rrd");
    record(&rrd, &[]);
    let report = check(&rrd, &dir.join("default"), &[]);
    assert!(report.contains("\"arm_survival\""), "{report}");

    // The workspace switched on: the clouds are there, and the arm still shows.
    let params = dir.join("workspace.toml");
    std::fs::write(&params, "show_workspace = true\n").expect("params");
    let ws = dir.join("workspace.rrd");
    record(
        &ws,
        &["--bridge-params", params.to_str().expect("utf-8 path")],
    );
    check(&ws, &dir.join("workspace"), &["--min-survival", "0.0"]);
}
