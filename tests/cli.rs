//! The model-facing commands as other programs drive them: `wmra model`, `wmra urdf`,
//! `wmra bench model`, `wmra workspace`.

mod common;

use std::io::Write;
use std::process::Stdio;

use common::{scratch, wmra};

#[test]
fn model_answers_json_lines_in_order_and_survives_bad_lines() {
    let mut child = wmra()
        .arg("model")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn");
    let input = concat!(
        r#"{"op":"fk","q":[0,0,0,0]}"#,
        "\n",
        "this is not json\n",
        r#"{"op":"ik","position":[0.2,0.3,0.25]}"#,
        "\n",
        r#"{"op":"ik","position":[0.31,0,0.1],"track":0,"limits":false}"#,
        "\n",
        r#"{"op":"ik","position":[0.31,0,0.1],"track":0}"#,
        "\n",
        r#"{"op":"inverse_dynamics","q":[1,0.5,0.5,0.1],"qd":[0.1,0.2,0.3,0.4],"qdd":[1,1,1,1]}"#,
        "\n",
        r#"{"op":"forward_dynamics","q":[1,0.5,0.5,0.1],"qd":[0,0,0,0],"tau":[0,0,0,0]}"#,
        "\n",
        r#"{"op":"fk","q":[0,0,0]}"#,
        "\n",
        r#"{"op":"teleport"}"#,
        "\n",
    );
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.as_bytes())
        .expect("write");
    let out = child.wait_with_output().expect("exits");
    assert!(out.status.success());
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .expect("utf8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("each answer is JSON"))
        .collect();
    assert_eq!(lines.len(), 9, "one answer per request line");
    let x = lines[0]["position"][0].as_f64().expect("x");
    assert!((x - 0.31).abs() < 1e-12, "stretched arm reaches a2 + a3");
    assert_eq!(lines[0]["transform"].as_array().expect("rows").len(), 4);
    assert!(lines[1]["error"]
        .as_str()
        .expect("error")
        .contains("malformed"));
    assert_eq!(lines[2]["q"].as_array().expect("q").len(), 4);
    let q: Vec<f64> = lines[3]["q"]
        .as_array()
        .expect("q")
        .iter()
        .map(|v| v.as_f64().expect("num"))
        .collect();
    assert!(
        q.iter().all(|v| v.abs() < 1e-9),
        "Pos1 with limits off is theta = 0: {q:?}"
    );
    assert!(
        lines[4]["error"]
            .as_str()
            .expect("error")
            .contains("theta3"),
        "Pos1 under Table 2 limits: {}",
        lines[4]
    );
    for key in ["tau", "mass_matrix", "velocity_terms", "gravity_terms"] {
        assert!(lines[5].get(key).is_some(), "{key} in {}", lines[5]);
    }
    assert_eq!(lines[6]["qdd"].as_array().expect("qdd").len(), 4);
    assert!(lines[7]["error"]
        .as_str()
        .expect("error")
        .contains("3 entries"));
    assert!(lines[8]["error"]
        .as_str()
        .expect("error")
        .contains("unknown"));
}

#[test]
fn model_config_selects_another_model_and_bad_configs_name_the_field() {
    let dir = scratch("cli-config");
    let good = dir.join("long.toml");
    std::fs::write(&good, "[geometry]\nd1 = 0.1\na2 = 0.25\na3 = 0.16\n").expect("write");
    let mut child = wmra()
        .args(["model", "--config"])
        .arg(&good)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(b"{\"op\":\"fk\",\"q\":[0,0,0,0]}\n")
        .expect("write");
    let out = child.wait_with_output().expect("exits");
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).expect("json");
    assert!(
        (v["position"][0].as_f64().expect("x") - 0.41).abs() < 1e-12,
        "{v}"
    );

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[geometry]\nd1 = 0.1\na2 = -0.15\na3 = 0.16\n").expect("write");
    let out = wmra()
        .args(["urdf", "--config"])
        .arg(&bad)
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("geometry.a2") && err.contains("> 0"), "{err}");
}

#[test]
fn urdf_names_the_joints_and_the_tool_frame() {
    let out = wmra().arg("urdf").output().expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("utf8");
    for name in [
        r#"<joint name="theta1""#,
        r#"<joint name="theta2""#,
        r#"<joint name="theta3""#,
        r#"<joint name="y_b""#,
        r#"<link name="end_effector""#,
    ] {
        assert!(text.contains(name), "{name} missing");
    }
}

#[test]
fn bench_model_prints_one_json_object() {
    let out = wmra()
        .args(["bench", "model", "--seconds", "0.05"])
        .output()
        .expect("runs");
    assert!(out.status.success());
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).expect("json");
    for key in ["inverse_dynamics_ns", "forward_dynamics_ns", "rk4_step_ns"] {
        assert!(v[key].as_f64().is_some_and(|x| x > 0.0), "{key}: {v}");
    }
}

#[test]
fn workspace_writes_the_maps_and_prints_the_table() {
    let dir = scratch("cli-workspace");
    for fmt in ["csv", "ply"] {
        let out = wmra()
            .args(["workspace", "--format", fmt, "--cell", "0.01", "--out"])
            .arg(&dir)
            .output()
            .expect("runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let table = String::from_utf8_lossy(&out.stdout);
        assert!(
            table.contains("xz_plane") && table.contains("full_fixed_base"),
            "{table}"
        );
        for name in ["xz_plane", "along_track", "full", "full_fixed_base"] {
            let f = dir.join(format!("{name}.{fmt}"));
            let text = std::fs::read_to_string(&f).expect("map written");
            assert!(text.lines().count() > 50, "{} has points", f.display());
            if fmt == "ply" {
                assert!(text.starts_with("ply\n"));
            }
        }
    }
    let out = wmra()
        .args(["workspace", "--cell", "5"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--cell"));
}

#[test]
fn run_refuses_service_parameter_files_out_of_bounds_naming_flag_and_field() {
    let dir = scratch("cli-params");
    for (flag, text, needle) in [
        (
            "--planner-params",
            "duration_safety = 0.5\n",
            "duration_safety",
        ),
        ("--dynamics-params", "kd = [1.0, -1.0, 0.0, 0.0]\n", "kd"),
        ("--plant-params", "dt = 0.5\n", "dt"),
        ("--bridge-params", "every = 0\n", "every"),
        ("--planner-params", "speed = 1.0\n", "speed"),
    ] {
        let f = dir.join("p.toml");
        std::fs::write(&f, text).expect("write");
        let out = wmra()
            .args(["run", "--goal", "0.2,0.3,0.25", flag])
            .arg(&f)
            .output()
            .expect("runs");
        assert!(!out.status.success(), "{flag} {text:?} must be refused");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(flag) && err.contains(needle),
            "{flag} {text:?}: {err}"
        );
    }
}
