//! `wmra report --out DIR` end to end: every file is written and non-trivial, and the numbers
//! on the page and in numbers.json are the model's, recomputed here independently (workspace
//! maps, inverse dynamics along the paper's cubic, the recorded co-simulation).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use approx::assert_relative_eq;
use wmra_model::dynamics::inverse_dynamics;
use wmra_model::ik::{self, IkOptions, TrackPolicy};
use wmra_model::trajectory::Trajectory;
use wmra_model::workspace::{self, WorkspaceSettings};
use wmra_model::{Model, Vector3, Vector4};
use wmra_report::Numbers;
use wmra_testkit::scratch;

/// Short runs keep the test within a minute in the dev profile.
const DURATION: f64 = 1.5;
const COMPARE_DURATION: f64 = 1.0;
const DT: f64 = 0.002;
const CELL: f64 = 0.01;

/// The paper's eq. 35-36, in metres.
const POS1: [f64; 3] = [0.31, 0.0, 0.10];
const POS2: [f64; 3] = [0.251, 0.645, 0.175];

fn run_report(out: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_wmra"))
        .arg("report")
        .arg("--out")
        .arg(out)
        .args(["--duration", &DURATION.to_string()])
        .args(["--compare-duration", &COMPARE_DURATION.to_string()])
        .args(["--dt", &DT.to_string()])
        .args(["--cell", &CELL.to_string()])
        .args(["--chain-cell", "0.05"])
        .args(["--timeout", "120"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn wmra report");
    let started = Instant::now();
    loop {
        match child.try_wait().expect("wait for wmra report") {
            Some(status) => {
                assert!(status.success(), "wmra report failed: {status}");
                break;
            }
            None if started.elapsed() > Duration::from_secs(300) => {
                let _ = child.kill();
                panic!("wmra report did not finish within 300 s");
            }
            None => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

fn peaks(tau: impl Iterator<Item = Vector4<f64>>) -> [f64; 4] {
    let mut p = [0.0_f64; 4];
    for f in tau {
        for (pi, fi) in p.iter_mut().zip(f.iter()) {
            *pi = pi.max(fi.abs());
        }
    }
    p
}

/// Peak |tau| of inverse dynamics along the paper's cubic from `q0` to `qf`, sampled at k dt.
fn cubic_peaks(model: &Model, q0: Vector4<f64>, qf: Vector4<f64>, duration: f64) -> [f64; 4] {
    let v5 = |q: Vector4<f64>| wmra_model::Vector5::new(q[0], q[1], q[2], q[3], 0.0);
    let traj = Trajectory::cubic(0.0, v5(q0), v5(qf), duration).expect("cubic");
    let n = (duration / DT).round() as usize;
    let v4 = |q: &wmra_model::Vector5<f64>| Vector4::new(q[0], q[1], q[2], q[3]);
    peaks((0..=n).map(|k| {
        let s = traj.sample(k as f64 * DT);
        inverse_dynamics(model, &v4(&s.q), &v4(&s.qd), &v4(&s.qdd))
    }))
}

fn assert_peaks(label: &str, got: [f64; 4], want: [f64; 4]) {
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(
            approx::relative_eq!(*g, *w, max_relative = 1e-9, epsilon = 1e-12),
            "{label}: peak {i} is {g} in numbers.json, recomputed {w}"
        );
    }
}

fn check_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}: no PNG signature",
        path.display()
    );
    assert!(
        bytes.len() > 20_000,
        "{}: only {} bytes",
        path.display(),
        bytes.len()
    );
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head = &text[..text.len().min(400)];
    assert!(
        head.contains("<svg"),
        "{}: no <svg root element",
        path.display()
    );
    assert!(
        text.trim_end().ends_with("</svg>"),
        "{}: not closed",
        path.display()
    );
    assert!(
        text.len() > 10_000,
        "{}: only {} bytes",
        path.display(),
        text.len()
    );
    assert!(
        text.contains("<text"),
        "{}: no text (axis labels)",
        path.display()
    );
}

#[test]
fn report_writes_every_file_and_the_models_numbers() {
    let out = scratch("report");
    run_report(&out);

    // Every file, non-trivial.
    let figures = [
        "fig04_workspace_xz",
        "fig05_workspace_along_track",
        "fig06_workspace_full",
        "fig07_path_3d",
        "fig08_path_xy",
        "fig09_path_xz",
        "fig10_path_yz",
        "fig11_joints_paper",
        "fig11_joints_limits",
        "fig12_torques_paper",
        "fig12_torques_limits",
        "compare_arm_torques_track_vs_fixed",
        "fig13_track_round_chair",
        "fig13b_rail_reach",
    ];
    let page = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    for stem in figures {
        check_png(&out.join(format!("{stem}.png")));
        check_svg(&out.join(format!("{stem}.svg")));
        assert!(
            page.contains(&format!("]({stem}.png)")),
            "page embeds {stem}.png"
        );
        assert!(
            page.contains(&format!("]({stem}.svg)")),
            "page links {stem}.svg"
        );
    }
    let numbers: Numbers = serde_json::from_str(
        &std::fs::read_to_string(out.join("numbers.json")).expect("numbers.json"),
    )
    .expect("numbers.json parses");

    // The paper's future work: the volumes grow fixed < straight < round < round + rail, only
    // the rail reaches the mouth, and the co-simulated run round the corner ends within 1 mm.
    let fut = numbers.future.as_ref().expect("the future-work section");
    let vol: Vec<f64> = fut.rows.iter().map(|r| r.volume_m3).collect();
    let keys: Vec<&str> = fut.rows.iter().map(|r| r.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "fixed",
            "straight",
            "round",
            "round_rail",
            "round_rail_theta2"
        ]
    );
    assert!(vol.windows(2).all(|w| w[0] < w[1]), "volumes {vol:?}");
    let mouth: Vec<bool> = fut.rows.iter().map(|r| r.reaches_mouth).collect();
    assert_eq!(
        mouth,
        [false, false, false, true, true],
        "the mouth needs the rail"
    );
    let corner = fut.corner_final_error_m.expect("the corner run");
    assert!(corner < 1e-3, "corner run final error {corner} m");
    let [s0, s1] = fut.corner_s.expect("the corner run's s");
    assert!(
        s0 == 0.0 && s1 > 0.54 + 0.05 * std::f64::consts::PI,
        "s {s0} -> {s1}"
    );
    assert!(page.contains("A run round the front-right corner"));
    assert!(out.join("run_corner.jsonl").exists());

    let model = Model::default();
    let free = model.without_limits();

    // Workspace: the maps again, same settings.
    let settings = WorkspaceSettings {
        cell: CELL,
        ..WorkspaceSettings::default()
    };
    let maps = workspace::maps(&model, &settings);
    let measure = |name: &str| {
        maps.iter()
            .find(|m| m.name == name)
            .map(|m| m.measure)
            .expect("map")
    };
    let w = &numbers.workspace;
    assert_relative_eq!(w.xz_plane_m2, measure("xz_plane"), max_relative = 1e-12);
    assert_relative_eq!(
        w.along_track_m3,
        measure("along_track"),
        max_relative = 1e-12
    );
    assert_relative_eq!(w.full_m3, measure("full"), max_relative = 1e-12);
    assert_relative_eq!(
        w.full_fixed_base_m3,
        measure("full_fixed_base"),
        max_relative = 1e-12
    );
    let ratio = measure("full") / measure("full_fixed_base");
    assert_relative_eq!(w.volume_ratio, ratio, max_relative = 1e-12);
    assert!(
        ratio > 4.0 && ratio < 7.0,
        "track/fixed volume ratio {ratio}"
    );
    assert!(
        page.contains(&format!("**{ratio:.2}**")),
        "page shows the ratio {ratio:.2}"
    );

    // Pos1 / Pos2 against Table 2.
    let pos1 = numbers
        .checks
        .iter()
        .find(|c| c.name == "Pos1")
        .expect("Pos1");
    assert!(!pos1.reachable_in_limits, "Pos1 needs theta3 = 0 < 10 deg");
    let pos2 = numbers
        .checks
        .iter()
        .find(|c| c.name == "Pos2")
        .expect("Pos2");
    assert_eq!(pos2.feasible_track_in_limits.len(), 1);
    assert_relative_eq!(pos2.feasible_track_in_limits[0][0], 0.48146, epsilon = 1e-5);
    assert_relative_eq!(pos2.feasible_track_in_limits[0][1], 0.49710, epsilon = 1e-5);

    // The paper's run: inverse dynamics along the paper's cubic from Pos1's pose to Pos2's
    // (limits off, y_b nearest to the start), and the recorded co-simulation.
    let no_limits = IkOptions {
        limits: false,
        track: TrackPolicy::Nearest(0.0),
    };
    let q0 = ik::solve(&free, &Vector3::from(POS1), &no_limits).expect("Pos1, limits off");
    let qf = ik::solve(&free, &Vector3::from(POS2), &no_limits).expect("Pos2, limits off");
    let paper = numbers.run("paper").expect("paper run");
    assert_relative_eq!(paper.duration_s, DURATION);
    assert_peaks(
        "paper planned",
        paper.planned.peak_abs,
        cubic_peaks(&model, q0, qf, DURATION),
    );
    let sim = paper.simulated.as_ref().expect("paper run simulated");
    assert!(sim.success, "the paper's run reaches Pos2");
    assert!(
        sim.final_tool_error_m < 1e-4,
        "tool error {}",
        sim.final_tool_error_m
    );
    let record = |name: &str| {
        let text = std::fs::read_to_string(out.join(name)).expect("record");
        wmra_bridge::recorder::parse_lines(&text).expect("record parses")
    };
    let lines = record("run_paper.jsonl");
    assert_eq!(lines.len() as u64, sim.steps + 1, "one line per plant step");
    assert_peaks(
        "paper commanded",
        sim.commanded.peak_abs,
        peaks(lines.iter().map(|l| Vector4::from_column_slice(&l.tau))),
    );
    let last = lines.last().expect("lines");
    let tool = wmra_model::kinematics::tool_position(&model, &Vector4::from_column_slice(&last.q));
    assert!(
        (tool - Vector3::from(POS2)).norm() < 1e-4,
        "ends at Pos2: {tool:?}"
    );
    for p in paper.planned.peak_abs.iter().chain(&sim.commanded.peak_abs) {
        assert!(page.contains(&format!("{p:.4}")) || page.contains(&format!("{p:.3}")));
    }

    // The run under Table 2 stays within the limits (up to the end stops' compliance).
    let limited = numbers.run("limits").expect("limits run");
    let lim = record("run_limits.jsonl");
    assert_peaks(
        "limits commanded",
        limited
            .simulated
            .as_ref()
            .expect("limits run simulated")
            .commanded
            .peak_abs,
        peaks(lim.iter().map(|l| Vector4::from_column_slice(&l.tau))),
    );
    for l in &lim {
        for (i, r) in model.limits().position.iter().enumerate() {
            assert!(
                r.contains(l.q[i], 1e-6),
                "step {}: q[{i}] = {} outside [{}, {}]",
                l.step,
                l.q[i],
                r.min,
                r.max
            );
        }
    }
    let end = Vector4::from_column_slice(&lim.last().expect("lines").q);
    let tool = wmra_model::kinematics::tool_position(&model, &end);
    assert!(
        (tool - Vector3::from(POS2)).norm() < 1e-4,
        "ends at Pos2: {tool:?}"
    );

    // Track vs fixed base: the same tool task, cubic from the same start pose.
    let c = numbers.comparison.as_ref().expect("comparison");
    let from = Vector3::from(wmra::report_cmd::COMPARE_FROM);
    let to = Vector3::from(wmra::report_cmd::COMPARE_TO);
    let at = |p: &Vector3<f64>, y: f64| {
        ik::solve(
            &model,
            p,
            &IkOptions {
                limits: true,
                track: TrackPolicy::Fixed(y),
            },
        )
        .expect("task pose in limits")
    };
    let start = at(&from, 0.0);
    let fixed = cubic_peaks(&model, start, at(&to, 0.0), COMPARE_DURATION);
    let track = cubic_peaks(&model, start, at(&to, to.y - from.y), COMPARE_DURATION);
    assert_peaks("fixed base", c.fixed.peak_abs, fixed);
    assert_peaks("track", c.track.peak_abs, track);
    let arm = |p: &[f64; 4]| p[0].max(p[1]).max(p[2]);
    assert_relative_eq!(
        c.peak_arm_ratio,
        arm(&track) / arm(&fixed),
        max_relative = 1e-9
    );
    assert_relative_eq!(c.track_travel_m, to.y - from.y, epsilon = 1e-12);
}
