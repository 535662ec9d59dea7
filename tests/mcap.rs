//! The MCAP output (`wmra export`, `wmra run --mcap`, `wmra run --fused --mcap`) read back by
//! the official Python readers (`tools/check_mcap.py`: `mcap`, `mcap-protobuf-support`,
//! `mcap-ros2-support`) and imported by the real Rerun CLI (`rerun mcap convert`, rerun-sdk
//! 0.36.3): every message of every channel decodes, one joint state and one `/tf` per record
//! line, q, qd and tau bit for bit, log times = round(step * dt * 1e9); the live writers'
//! data sections equal the export's byte for byte; a run killed with SIGKILL leaves a file
//! read up to its last complete chunk.
//!
//! Needs `python3` with the packages of tools/requirements.txt and their `rerun` on the PATH
//! (`tools/test` sets up both). Without them the tests fail with the install hint;
//! `WMRA_SKIP_PYTHON_CHECKS=1` skips them instead, saying so loudly (the policy of
//! `crates/model/tests/common/python.rs`).

mod common;
#[path = "../crates/model/tests/common/python.rs"]
mod python;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{read_record, scratch, wmra};
use serde_json::Value;
use wmra_model::chain::Chain;

const DT: f64 = 0.001;
const GOAL: &str = "0.20,0.30,0.25";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn require_readers(check: &str) -> bool {
    python::require_imports(
        Command::new("python3"),
        "mcap, mcap_protobuf, mcap_ros2",
        check,
        python::INSTALL_HINT,
    )
}

fn run_wmra(args: &[&str], what: &str) -> String {
    let o = wmra().args(args).output().expect("wmra runs");
    common::ok_stdout(&o, what)
}

/// `tools/check_mcap.py` on `mcap` against `record`: its JSON report.
fn check(mcap: &Path, record: &Path, extra: &[&str]) -> Value {
    let o = Command::new("python3")
        .arg(repo().join("tools/check_mcap.py"))
        .arg(mcap)
        .arg(record)
        .args(["--dt", &DT.to_string()])
        .args(extra)
        .output()
        .expect("python3 tools/check_mcap.py");
    let out = common::ok_stdout(&o, "tools/check_mcap.py");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("check_mcap.py printed {out:?}: {e}"))
}

/// The bytes before the summary section (the footer's `summary_start`): header, schemas,
/// channels, URDF, scene and every chunk with its message indexes.
fn data_section(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).expect("read mcap");
    // Footer record: opcode, length (8), summary_start (8), summary_offset_start (8), crc (4),
    // then the 8-byte magic.
    let at = bytes.len() - 8 - 28;
    assert_eq!(bytes[at - 1], 0x02, "{}: no footer", path.display());
    let start = u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes")) as usize;
    bytes[..start].to_vec()
}

fn assert_report(report: &Value, lines: &[wmra_bridge::Line], chain: &Chain) {
    let n = lines.len() as u64;
    for topic in ["/wmra/plant_step", "/joint_states", "/tf"] {
        assert_eq!(
            report["messages"][topic].as_u64(),
            Some(n),
            "{topic}: {report}"
        );
    }
    assert_eq!(report["messages"]["/scene"].as_u64(), Some(1), "{report}");
    let names: Vec<&str> = report["joint_names"]
        .as_array()
        .expect("names")
        .iter()
        .map(|v| v.as_str().expect("name"))
        .collect();
    assert_eq!(names, chain.joint_names(), "{report}");
    let frames: Vec<&str> = report["frames"]
        .as_array()
        .expect("frames")
        .iter()
        .map(|p| p[1].as_str().expect("child"))
        .collect();
    assert_eq!(frames, wmra_bridge::mcap::tf_frames(chain), "{report}");
    // The tool composed from /tf is the model's forward kinematics of the last line.
    let last = lines.last().expect("a line");
    let tool = chain.tool_position(&last.q.to_vector5());
    let got = &report["tool_last"];
    for (i, want) in [tool.x, tool.y, tool.z].into_iter().enumerate() {
        let g = got[i].as_f64().expect("tool coordinate");
        assert!(
            (g - want).abs() < 1e-12,
            "tool from /tf {got} vs FK {tool:?}: {report}"
        );
    }
}

#[test]
fn export_live_and_fused_runs_agree_with_the_record() {
    if !require_readers("the MCAP files read back by the Python mcap readers") {
        return;
    }
    let dir = scratch("mcap-export");
    let p = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let flags = ["--goal", GOAL, "--duration", "2"];
    let mut fused = vec!["run", "--fused", "--record"];
    let (fr, fm) = (p("fused.jsonl"), p("fused.mcap"));
    fused.extend([fr.as_str(), "--mcap", fm.as_str()]);
    fused.extend(flags);
    run_wmra(&fused, "wmra run --fused --mcap");
    let mut bus = vec!["run", "--record"];
    let (br, bm) = (p("bus.jsonl"), p("bus.mcap"));
    bus.extend([br.as_str(), "--mcap", bm.as_str()]);
    bus.extend(flags);
    run_wmra(&bus, "wmra run --mcap");
    let em = p("export.mcap");
    let said = run_wmra(
        &["export", fr.as_str(), "--mcap", em.as_str()],
        "wmra export",
    );
    let lines = read_record(Path::new(&fr));
    assert!(
        said.contains(&format!("{} steps", lines.len())),
        "wmra export said {said:?}"
    );
    assert_eq!(lines, read_record(Path::new(&br)), "the two runs' records");
    let chain = Chain::default();
    for m in [&em, &fm, &bm] {
        let report = check(Path::new(m), Path::new(&fr), &[]);
        assert_report(&report, &lines, &chain);
        assert!(report["chunks"].as_u64().unwrap_or(0) >= 2, "{report}");
        assert_eq!(
            report["attachments"],
            serde_json::json!(["robot_description.urdf"]),
            "{report}"
        );
    }
    // One writer: the live files' data sections are the export's, byte for byte.
    let exported = data_section(Path::new(&em));
    assert!(data_section(Path::new(&fm)) == exported, "fused vs export");
    assert!(data_section(Path::new(&bm)) == exported, "bus vs export");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rail_on_the_track_round_the_chair_has_its_frames_and_no_urdf() {
    if !require_readers("the MCAP export of a rail model read back") {
        return;
    }
    let dir = scratch("mcap-rail");
    let model = repo().join("examples/models/around-chair-rail.toml");
    let model = model.to_string_lossy().into_owned();
    let (rec, mcap) = (dir.join("r.jsonl"), dir.join("r.mcap"));
    let (rec_s, mcap_s) = (
        rec.to_string_lossy().into_owned(),
        mcap.to_string_lossy().into_owned(),
    );
    run_wmra(
        &[
            "run",
            "--fused",
            "--model",
            &model,
            "--goal",
            "0.10,0.30,0.30",
            "--duration",
            "1",
            "--record",
            &rec_s,
        ],
        "wmra run --fused (rail)",
    );
    let said = run_wmra(
        &["export", &rec_s, "--mcap", &mcap_s, "--model", &model],
        "wmra export (rail)",
    );
    assert!(said.contains("no URDF"), "{said}");
    let chain = Chain::from_file(Path::new(&model)).expect("model");
    let lines = read_record(&rec);
    assert_eq!(lines[0].dof(), 5);
    let report = check(&mcap, &rec, &["--no-urdf"]);
    assert_report(&report, &lines, &chain);
    assert!(
        report["frames"].to_string().contains("\"slider\""),
        "{report}"
    );
    // The 4-DOF default model refuses the 5-DOF record, naming the line and the DOF.
    let o = wmra()
        .args(["export", &rec_s, "--mcap", &mcap_s])
        .output()
        .expect("wmra export");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("the line of step 0 has 5 entries per joint vector, the model has 4 DOF"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `rerun` of the Python environment (rerun-sdk 0.36.3), or a failure with the hint.
fn rerun_cli(check: &str) -> Option<Command> {
    if !python::require_imports(
        Command::new("python3"),
        "rerun",
        check,
        python::INSTALL_HINT,
    ) {
        return None;
    }
    let v = Command::new("rerun").arg("--version").output();
    match v {
        Ok(o) if String::from_utf8_lossy(&o.stdout).contains("rerun-cli 0.36.3") => {}
        other => panic!(
            "{check}: the rerun CLI 0.36.3 is not on the PATH ({other:?}); install it with `{}` \
             and put its bin folder first on the PATH (tools/test does)",
            python::INSTALL_HINT
        ),
    }
    let mut c = Command::new("rerun");
    c.env("RERUN_ANALYTICS", "0");
    Some(c)
}

/// Rows per entity path and its data columns, from `rerun rrd print`'s chunk lines
/// (`Chunk(..) with N rows (..) - /entity - data columns: [..]`).
fn rows(print: &str) -> Vec<(String, u64, String)> {
    print
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("Chunk(")?;
            let (_, rest) = rest.split_once(" with ")?;
            let (n, rest) = rest.split_once(" rows")?;
            let (_, rest) = rest.split_once(") - ")?;
            let (entity, cols) = rest.split_once(" - data columns: ")?;
            Some((entity.to_string(), n.parse().ok()?, cols.to_string()))
        })
        .collect()
}

#[test]
fn the_rerun_cli_imports_the_mcap_with_its_transforms() {
    let Some(_) = rerun_cli("the Rerun CLI's MCAP import") else {
        return;
    };
    let dir = scratch("mcap-rerun");
    let (rec, mcap, rrd) = (dir.join("r.jsonl"), dir.join("r.mcap"), dir.join("r.rrd"));
    let s = |p: &Path| p.to_string_lossy().into_owned();
    run_wmra(
        &[
            "run",
            "--fused",
            "--goal",
            GOAL,
            "--duration",
            "0.5",
            "--record",
            &s(&rec),
        ],
        "wmra run --fused",
    );
    run_wmra(&["export", &s(&rec), "--mcap", &s(&mcap)], "wmra export");
    let n = read_record(&rec).len() as u64;
    let cli = || rerun_cli("the Rerun CLI's MCAP import").expect("rerun");
    let o = cli()
        .args(["mcap", "convert"])
        .arg(&mcap)
        .arg("-o")
        .arg(&rrd)
        .args(["--timeline-type", "duration"])
        .stdin(Stdio::null())
        .output()
        .expect("rerun mcap convert");
    common::ok_stdout(&o, "rerun mcap convert");
    let o = cli()
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .expect("rerun rrd verify");
    common::ok_stdout(&o, "rerun rrd verify");
    let o = cli()
        .args(["rrd", "print"])
        .arg(&rrd)
        .output()
        .expect("rerun rrd print");
    let print = common::ok_stdout(&o, "rerun rrd print");
    let rows = rows(&print);
    let count = |entity: &str, column: &str| -> u64 {
        rows.iter()
            .filter(|(e, _, c)| e == entity && c.contains(column))
            .map(|(_, n, _)| n)
            .sum()
    };
    let frames = wmra_bridge::mcap::tf_frames(&Chain::default());
    // foxglove.FrameTransforms become Transform3D rows, one per frame and step, with the
    // frames' names; the joint states become plotted scalars.
    for column in [
        "Transform3D:translation",
        "Transform3D:quaternion",
        "Transform3D:child_frame",
        "Transform3D:parent_frame",
    ] {
        assert_eq!(
            count("/tf", column),
            n * frames.len() as u64,
            "{column}:\n{print}"
        );
    }
    for entity in [
        "/joint_states/position",
        "/joint_states/velocity",
        "/joint_states/effort",
    ] {
        assert_eq!(count(entity, "Scalars:scalars"), n, "{entity}:\n{print}");
    }
    assert_eq!(
        count("/wmra/plant_step", "wmra.v1.PlantStep:message"),
        n,
        "{print}"
    );
    assert_eq!(
        count("/scene", "foxglove.SceneUpdate:message"),
        1,
        "{print}"
    );
    assert!(count("/__mcap_attachments", "data") >= 1, "{print}");
    assert!(
        count("/__mcap_metadata", "robot_description") >= 1,
        "{print}"
    );
    // The frames by name, on the MCAP's log-time timeline (sim time).
    let o = cli()
        .args(["rrd", "print", "-vvv"])
        .arg(&rrd)
        .output()
        .expect("rerun rrd print -vvv");
    let full = common::ok_stdout(&o, "rerun rrd print -vvv");
    for f in frames.iter().chain(["chair"].iter()) {
        assert!(full.contains(f), "frame {f} not in the .rrd");
    }
    assert!(
        full.contains("index_name: message_log_time"),
        "no log-time timeline"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_killed_mid_file_leaves_its_complete_chunks() {
    if !require_readers("the MCAP file of a killed run read back") {
        return;
    }
    let dir = scratch("mcap-kill");
    let (rec, mcap) = (dir.join("k.jsonl"), dir.join("k.mcap"));
    let mut child = wmra()
        .args(["run", "--goal", GOAL, "--duration", "120", "--record"])
        .arg(&rec)
        .arg("--mcap")
        .arg(&mcap)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn wmra run");
    // Several chunks in, well before the end (120 000 steps).
    let started = Instant::now();
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 2_000_000 {
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the run ended before it was killed"
        );
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the MCAP file did not grow to 2 MB within 120 s"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    let cut = read_record(&rec).len();
    let bytes = std::fs::read(&mcap).expect("read");
    assert_ne!(
        &bytes[bytes.len() - 8..],
        b"\x89MCAP0\r\n",
        "the file has its footer: not cut"
    );
    // The killed run's own record is cut too (its writer buffers otherwise): the file is
    // checked against the whole run's record, a lockstep run being the same every time.
    let full = dir.join("full.jsonl");
    let o = wmra()
        .args([
            "run",
            "--fused",
            "--goal",
            GOAL,
            "--duration",
            "120",
            "--record",
        ])
        .arg(&full)
        .output()
        .expect("wmra run --fused");
    common::ok_stdout(&o, "the whole run (--fused)");
    let lines = read_record(&full);
    assert!(
        cut < lines.len(),
        "the run was not cut: {cut} lines of {}",
        lines.len()
    );
    let report = check(&mcap, &full, &["--truncated"]);
    let got = report["messages"]["/wmra/plant_step"].as_u64().unwrap_or(0);
    assert!(got >= 1000, "{report}");
    assert_eq!(report["first_step"].as_u64(), Some(0), "{report}");
    assert_eq!(report["last_step"].as_u64(), Some(got - 1), "{report}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_mcap_flags_name_the_flag() {
    let dir = scratch("mcap-flags");
    let rec = dir.join("r.jsonl");
    std::fs::write(
        &rec,
        "{\"step\":0,\"t\":0.0,\"q\":[0,0,0,0],\"qd\":[0,0,0,0],\"tau\":[0,0,0,0]}\n",
    )
    .expect("write");
    let bad = dir.join("missing-dir/x.mcap");
    let bad_s = bad.to_string_lossy().into_owned();
    let rec_s = rec.to_string_lossy().into_owned();
    for args in [
        vec!["export", rec_s.as_str(), "--mcap", bad_s.as_str()],
        vec!["run", "--fused", "--goal", GOAL, "--mcap", bad_s.as_str()],
        vec!["run", "--goal", GOAL, "--mcap", bad_s.as_str()],
    ] {
        let o = wmra().args(&args).output().expect("wmra");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} exited 0");
        assert!(
            err.contains(&format!("--mcap {bad_s}")) && err.contains("No such file"),
            "{args:?}: {err}"
        );
    }
    let o = wmra()
        .args(["bridge", "--record", &rec_s, "--append", "--mcap", &bad_s])
        .output()
        .expect("wmra bridge");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("--mcap") && err.contains("--append"), "{err}");
    // Lines out of order are refused naming both steps.
    std::fs::write(
        &rec,
        "{\"step\":1,\"t\":0.001,\"q\":[0,0,0,0],\"qd\":[0,0,0,0],\"tau\":[0,0,0,0]}\n\
         {\"step\":0,\"t\":0.0,\"q\":[0,0,0,0],\"qd\":[0,0,0,0],\"tau\":[0,0,0,0]}\n",
    )
    .expect("write");
    let out = dir.join("o.mcap");
    let o = wmra()
        .args(["export", &rec_s, "--mcap"])
        .arg(&out)
        .output()
        .expect("wmra export");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("the line of step 0") && err.contains("after the line of step 1"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
