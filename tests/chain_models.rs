//! Every offline command takes every model file: `wmra model`, `wmra urdf`, `wmra bench
//! model`, `wmra workspace`, `wmra report` and `wmra sweep` on the example models round the
//! chair (`examples/models/around-chair.toml`, 4 DOF) and with its rail
//! (`around-chair-rail.toml`, 5 DOF), and the default model's outputs of these commands stay
//! what the 4-DOF closed forms give.

mod common;

use std::path::{Path, PathBuf};

use common::{scratch, wmra};
use wmra_model::chain::Chain;

const MODELS: [&str; 2] = [
    "examples/models/around-chair.toml",
    "examples/models/around-chair-rail.toml",
];

fn model_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn stdout_of(args: &[&str]) -> String {
    let out = wmra().args(args).output().expect("wmra runs");
    assert!(
        out.status.success(),
        "wmra {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf8")
}

#[test]
fn model_answers_fk_and_ik_on_the_chain_models() {
    for rel in MODELS {
        let path = model_path(rel);
        let chain = Chain::from_file(&path).expect("example model loads");
        let dof = chain.dof();
        let mut q = vec![0.3, 0.4, 0.8, 0.6];
        if dof == 5 {
            q.push(0.1);
        }
        let qs = q.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
        let input = format!(
            "{{\"op\":\"info\"}}\n{{\"op\":\"fk\",\"q\":[{qs}]}}\n{{\"op\":\"inverse_dynamics\",\"q\":[{qs}],\"qd\":[{qs}],\"qdd\":[{qs}]}}\n"
        );
        let mut child = wmra()
            .args(["model", "--model"])
            .arg(&path)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("wmra model");
        {
            use std::io::Write as _;
            let mut stdin = child.stdin.take().expect("stdin");
            stdin.write_all(input.as_bytes()).expect("write");
        }
        let out = child.wait_with_output().expect("wait");
        assert!(out.status.success(), "{rel}: {out:?}");
        let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).expect("json line"))
            .collect();
        assert_eq!(lines.len(), 3, "{rel}: {lines:?}");
        assert_eq!(lines[0]["dof"], dof, "{rel}: {}", lines[0]);
        // FK equals the library's chain FK bit for bit (JSON round-trips f64 exactly).
        let qv = chain.joints("q", &q).expect("q");
        let p = chain.tool_position(&qv);
        let got: Vec<f64> = lines[1]["position"]
            .as_array()
            .unwrap_or_else(|| panic!("{rel}: fk answer {}", lines[1]))
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        assert_eq!(got, vec![p.x, p.y, p.z], "{rel}");
        // IK of that point lands on it (the chain's own solver, through the command).
        let ik = stdout_with_input(
            &path,
            &format!("{{\"op\":\"ik\",\"position\":[{},{},{}]}}\n", p.x, p.y, p.z),
        );
        let v: serde_json::Value = serde_json::from_str(ik.trim()).expect("ik json");
        let sol: Vec<f64> = v["q"]
            .as_array()
            .unwrap_or_else(|| panic!("{rel}: ik answer {v}"))
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect();
        assert_eq!(sol.len(), dof, "{rel}: {v}");
        let reached = chain.tool_position(&chain.joints("q", &sol).expect("q"));
        assert!((reached - p).norm() < 1e-9, "{rel}: {v}");
        let lim = chain.position_limits();
        for (i, x) in sol.iter().enumerate() {
            assert!(
                lim[i].contains(*x, 0.0),
                "{rel}: q[{i}] = {x} out of limits"
            );
        }
    }
}

fn stdout_with_input(model: &Path, input: &str) -> String {
    let mut child = wmra()
        .args(["model", "--model"])
        .arg(model)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("wmra model");
    {
        use std::io::Write as _;
        let mut stdin = child.stdin.take().expect("stdin");
        stdin.write_all(input.as_bytes()).expect("write");
    }
    let out = child.wait_with_output().expect("wait");
    assert!(out.status.success(), "{out:?}");
    String::from_utf8(out.stdout).expect("utf8")
}

#[test]
fn urdf_refuses_a_curved_track_without_a_mount_and_writes_one_with_it() {
    for rel in MODELS {
        let path = model_path(rel);
        let out = wmra()
            .args(["urdf", "--model"])
            .arg(&path)
            .output()
            .expect("wmra urdf");
        assert!(
            !out.status.success(),
            "{rel}: a curved track has no URDF joint"
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--track"), "{rel}: {err}");
        let p = path.to_string_lossy().to_string();
        let text = stdout_of(&["urdf", "--model", &p, "--track", "0.9"]);
        assert!(text.contains(r#"<link name="end_effector""#), "{rel}");
        assert_eq!(
            text.contains(r#"<joint name="z_b""#),
            rel.ends_with("-rail.toml"),
            "{rel}: the rail is a prismatic joint"
        );
        let out = wmra()
            .args(["urdf", "--model", &p, "--track", "99"])
            .output()
            .expect("wmra urdf");
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("99") && err.contains("track"), "{rel}: {err}");
    }
}

#[test]
fn bench_model_runs_the_chain_models() {
    for rel in MODELS {
        let p = model_path(rel).to_string_lossy().to_string();
        let text = stdout_of(&["bench", "model", "--seconds", "0.05", "--model", &p]);
        let v: serde_json::Value = serde_json::from_str(text.trim()).expect("json");
        for key in ["inverse_dynamics_ns", "forward_dynamics_ns", "rk4_step_ns"] {
            assert!(v[key].as_f64().is_some_and(|x| x > 0.0), "{rel} {key}: {v}");
        }
    }
}

#[test]
fn workspace_gives_the_reach_of_the_track_round_the_chair_and_the_rail() {
    let dir = scratch("chain-workspace");
    let mut volumes = Vec::new();
    for rel in MODELS {
        let p = model_path(rel).to_string_lossy().to_string();
        let out_dir = dir.join(rel.replace('/', "_"));
        let od = out_dir.to_string_lossy().to_string();
        let table = stdout_of(&["workspace", "--model", &p, "--cell", "0.04", "--out", &od]);
        let rows: Vec<&str> = ["fixed_base", "track", "track_rail"]
            .into_iter()
            .filter(|k| table.lines().any(|l| l.starts_with(&format!("{k} "))))
            .collect();
        let rail = rel.ends_with("-rail.toml");
        assert_eq!(rows.len(), if rail { 3 } else { 2 }, "{rel}: {table}");
        let volume = |key: &str| -> f64 {
            table
                .lines()
                .find(|l| l.starts_with(&format!("{key} ")))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{rel}: no volume for {key}: {table}"))
        };
        // The track round the chair adds volume to the fixed mount, the rail more.
        assert!(volume("track") > 2.0 * volume("fixed_base"), "{table}");
        if rail {
            assert!(volume("track_rail") > volume("track"), "{table}");
        }
        for key in rows {
            let f = out_dir.join(format!("{key}.csv"));
            let text = std::fs::read_to_string(&f).expect("points written");
            let n = text.lines().count() - 1;
            // As many points as cubes: volume / cell³.
            let cubes = (volume(key) / 0.04f64.powi(3)).round() as usize;
            assert_eq!(n, cubes, "{}", f.display());
        }
        volumes.push(volume("track"));
    }
    // The rail file's track is the same track: the same 4-DOF volume.
    assert_eq!(volumes[0], volumes[1]);
}

#[test]
fn report_takes_a_chain_model_file() {
    let dir = scratch("chain-report");
    let p = model_path(MODELS[1]).to_string_lossy().to_string();
    let od = dir.to_string_lossy().to_string();
    let out = wmra()
        .args([
            "report",
            "--no-sim",
            "--cell",
            "0.02",
            "--chain-cell",
            "0.05",
            "--model",
            &p,
            "--out",
            &od,
        ])
        .output()
        .expect("wmra report");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let numbers: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("numbers.json")).expect("numbers.json"),
    )
    .expect("json");
    let text = numbers.to_string();
    assert!(text.contains("model_file"), "the file's own row: {text}");
    let page = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    assert!(
        page.contains("around-chair-rail.toml"),
        "the model source is named"
    );
}

#[test]
fn sweep_runs_four_and_five_dof_models_in_one_grid() {
    let dir = scratch("chain-sweep");
    for rel in MODELS {
        let name = Path::new(rel).file_name().expect("name");
        std::fs::copy(model_path(rel), dir.join(name)).expect("copy model");
    }
    let file = dir.join("grid.toml");
    std::fs::write(
        &file,
        "[base]\ngoal = [-0.48, 0.69, 0.36]\nduration = 3.0\n\n\
         [grid]\nmodel = [\"around-chair.toml\", \"around-chair-rail.toml\"]\n\n\
         [[run]]\n\n\
         [[run]]\ntrack_position = 0.95\nrail_position = 0.1\n",
    )
    .expect("write");
    let out = dir.join("out");
    let o = wmra()
        .arg("sweep")
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .arg("--records")
        .output()
        .expect("wmra sweep");
    assert!(o.status.success(), "{o:?}");
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}: {header:?}"))
    };
    let rows: Vec<Vec<String>> = lines
        .map(|l| {
            // No quoted commas in these rows but the reason: split it off first.
            let (head, rest) = l.split_once(",\"").unwrap_or((l, ""));
            let (reason, tail) = rest.split_once("\",").unwrap_or((rest, ""));
            let mut v: Vec<String> = head.split(',').map(str::to_string).collect();
            v.push(reason.to_string());
            v.extend(tail.split(',').map(str::to_string));
            v
        })
        .collect();
    assert_eq!(rows.len(), 4, "{csv}");
    let (model, success, zb) = (col("model"), col("success"), col("peak_f_z_b_n"));
    for r in &rows {
        let rail = r[model].ends_with("-rail.toml");
        let fixed_rail = r[col("rail_position")] == "0.1";
        if rail || !fixed_rail {
            assert_eq!(r[success], "true", "{r:?}");
        }
        // The rail's force is measured for 5-DOF rows only (a 4-DOF row given a z_b is
        // refused: invalid_goal).
        assert_eq!(!r[zb].is_empty(), rail, "{r:?}");
        if !rail && fixed_rail {
            assert!(r.iter().any(|c| c.contains("invalid_goal")), "{r:?}");
        }
    }
    // A 5-DOF row's record is the fused run's with the equivalent flags.
    let i = rows
        .iter()
        .position(|r| r[model].ends_with("-rail.toml") && r[col("rail_position")] == "0.1")
        .expect("a railed row");
    let rec = dir.join("fused.jsonl");
    let o = wmra()
        .current_dir(&dir)
        .args([
            "run",
            "--fused",
            "--model",
            "around-chair-rail.toml",
            "--goal=-0.48,0.69,0.36",
            "--duration",
            "3.0",
            "--track",
            "0.95",
            "--rail",
            "0.1",
            "--record",
        ])
        .arg(&rec)
        .output()
        .expect("wmra run --fused");
    assert!(o.status.success(), "{o:?}");
    let a = std::fs::read(&rec).expect("record");
    let b = std::fs::read(out.join("runs").join(format!("{i}.jsonl"))).expect("sweep record");
    assert!(
        a == b,
        "row {i}: the sweep's record differs from wmra run --fused's"
    );
}
