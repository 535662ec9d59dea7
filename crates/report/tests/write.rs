//! `wmra_report::write` on a small synthetic report: every file is written, the numbers are
//! the traces', and inconsistent input is refused.

use approx::assert_relative_eq;
use wmra_model::dynamics::inverse_dynamics;
use wmra_model::kinematics::tool_position;
use wmra_model::trajectory::Trajectory;
use wmra_model::workspace::{self, WorkspaceSettings};
use wmra_model::{Model, Range, Vector3, Vector4, Vector5};
use wmra_report::{
    Comparison, CornerRun, Future, Param, PointCheck, ReachRow, Report, ReportError, Scenario,
    SimRun, Trace, Workspace,
};

fn future() -> Future {
    let row = |key: &str, v: f64, mouth: Result<(f64, f64), String>| ReachRow {
        key: key.to_string(),
        name: key.replace('_', " "),
        volume_m3: v,
        z_range: [0.13, 0.39],
        floor_area_m2: 0.0,
        mouth,
    };
    let cube = |c: Vector3<f64>| -> Vec<Vector3<f64>> {
        (0..125)
            .map(|i| c + Vector3::new((i % 5) as f64, ((i / 5) % 5) as f64, (i / 25) as f64) * 0.02)
            .collect()
    };
    let t: Vec<f64> = (0..50).map(|k| k as f64 * 0.02).collect();
    let tool: Vec<Vector3<f64>> = t
        .iter()
        .map(|&s| Vector3::new(-0.2 * s, 0.6 + 0.2 * s, 0.2))
        .collect();
    Future {
        model_file: "examples/models/around-chair.toml".to_string(),
        floor_z: -0.7,
        mouth: Vector3::new(-0.25, 0.15, 0.45),
        rail: [-0.5, 0.3],
        d1: 0.1,
        track_length: 1.694,
        track: (0..=20)
            .map(|k| Vector3::new(0.0, 0.54 * k as f64 / 20.0, 0.0))
            .collect(),
        cell: 0.02,
        rows: vec![
            row("fixed", 0.0175, Err("out of reach".to_string())),
            row("straight", 0.0962, Err("out of reach".to_string())),
            row("round", 0.2425, Err("out of reach".to_string())),
            row("round_rail", 1.184, Ok((0.079, 0.183))),
        ],
        clouds: vec![
            ("round".to_string(), cube(Vector3::new(-0.2, 0.6, 0.2))),
            (
                "round_rail".to_string(),
                cube(Vector3::new(-0.2, 0.6, -0.2)),
            ),
        ],
        corner: Some(CornerRun {
            command: "wmra run --model examples/models/around-chair.toml --goal=-0.2,0.8,0.2"
                .to_string(),
            goal: *tool.last().expect("points"),
            s: [0.3, 0.8],
            t,
            planned_tool: tool.clone(),
            simulated_tool: tool.clone(),
            carriage: tool.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect(),
            final_error_m: 2e-4,
            record_file: Some("corner.jsonl".to_string()),
        }),
    }
}

struct Sample4 {
    q: Vector4<f64>,
    qd: Vector4<f64>,
    qdd: Vector4<f64>,
}

fn v5(q: &Vector4<f64>) -> Vector5<f64> {
    Vector5::new(q[0], q[1], q[2], q[3], 0.0)
}

fn cubic_trace(model: &Model, q0: Vector4<f64>, qf: Vector4<f64>, tf: f64, dt: f64) -> Trace {
    let traj = Trajectory::cubic(0.0, v5(&q0), v5(&qf), tf).expect("cubic");
    let mut tr = Trace::default();
    let n = (tf / dt).round() as usize;
    for k in 0..=n {
        let t = k as f64 * dt;
        let s5 = traj.sample(t);
        let four = |v: &Vector5<f64>| Vector4::new(v[0], v[1], v[2], v[3]);
        let s = (four(&s5.q), four(&s5.qd), four(&s5.qdd));
        let s = Sample4 {
            q: s.0,
            qd: s.1,
            qdd: s.2,
        };
        tr.t.push(t);
        tr.q.push(s.q);
        tr.tau.push(inverse_dynamics(model, &s.q, &s.qd, &s.qdd));
        tr.tool.push(tool_position(model, &s.q));
    }
    tr
}

fn report() -> Report {
    let model = Model::default();
    let settings = WorkspaceSettings {
        joint_samples: 6,
        cell: 0.03,
        track_samples: 3,
    };
    let q0 = Vector4::new(0.2, 0.3, 1.0, 0.0);
    let qf = Vector4::new(1.2, 0.5, 0.6, 0.3);
    let planned = cubic_trace(&model, q0, qf, 1.0, 0.01);
    let mut sim = planned.clone();
    for f in &mut sim.tau {
        f[1] += 0.01;
    }
    let fixed = cubic_trace(&model, q0, Vector4::new(1.0, 0.4, 0.7, 0.0), 1.0, 0.01);
    let track = cubic_trace(&model, q0, Vector4::new(0.2, 0.3, 1.0, 0.2), 1.0, 0.01);
    let still = cubic_trace(&model, q0, q0, 1.0, 0.01);
    Report {
        model: model.clone(),
        model_source: "default".to_string(),
        command: "test".to_string(),
        parameters: vec![Param::new("dt", "0.01 s", "test")],
        workspace: Workspace {
            maps: workspace::maps(&model, &settings),
            settings,
        },
        checks: vec![PointCheck {
            name: "Pos2".to_string(),
            target: tool_position(&model, &qf),
            feasible_in_limits: vec![Range::new(0.25, 0.35)],
            feasible_no_limits: vec![Range::new(0.2, 0.4)],
            in_limits: Ok(qf),
            no_limits: Some(qf),
        }],
        scenarios: vec![Scenario {
            key: "demo".to_string(),
            title: "demo motion".to_string(),
            description: "a test motion.".to_string(),
            limits: true,
            start_q: q0,
            target_q: qf,
            duration: 1.0,
            planned,
            simulated: Some(SimRun {
                trace: sim,
                success: true,
                reason: "at rest".to_string(),
                final_tool_error: 1e-9,
                steps: 100,
                record_file: None,
            }),
        }],
        comparison: Some(Comparison {
            description: "a test task.".to_string(),
            from: tool_position(&model, &q0),
            to: Vector3::new(0.1, 0.2, 0.3),
            duration: 1.0,
            fixed,
            track,
            carriage_still: still,
        }),
        notes: vec!["a note".to_string()],
        future: Some(future()),
    }
}

#[test]
fn writes_every_file_with_the_traces_numbers() {
    let dir = std::env::temp_dir().join(format!("wmra-report-write-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let r = report();
    let mut steps = Vec::new();
    let written = wmra_report::write(&dir, &r, &mut |s: &str| steps.push(s.to_string()))
        .expect("report written");
    assert_eq!(steps.len(), wmra_report::steps(&r));
    // 7 shared figures + Fig. 11 and 12 for the one scenario + the comparison + Fig. 13 and
    // the rail's, PNG and SVG, then numbers.json and report.md.
    assert_eq!(written.files.len(), 2 * 12 + 2);
    for f in &written.files {
        let len = std::fs::metadata(f).expect("file").len();
        assert!(len > 1000, "{}: {len} bytes", f.display());
    }
    let n = &written.numbers;
    let run = n.run("demo").expect("run");
    let peak1 = r.scenarios[0]
        .planned
        .tau
        .iter()
        .map(|f| f[1].abs())
        .fold(0.0, f64::max);
    assert_relative_eq!(run.planned.peak_abs[1], peak1);
    let sim = run.simulated.as_ref().expect("sim");
    assert_relative_eq!(
        sim.commanded.peak_abs[1],
        peak1 + 0.01,
        max_relative = 1e-12
    );
    assert!(sim.max_tracking_error_m < 1e-12, "same tool path");
    let c = n.comparison.as_ref().expect("comparison");
    assert_relative_eq!(c.track_travel_m, 0.2, epsilon = 1e-12);
    assert_relative_eq!(c.peak_arm_ratio, c.track.peak_arm / c.fixed.peak_arm);
    let back: wmra_report::Numbers = serde_json::from_str(
        &std::fs::read_to_string(dir.join(wmra_report::NUMBERS)).expect("numbers.json"),
    )
    .expect("parses");
    assert_eq!(&back, n, "numbers.json round-trips");
    let page = std::fs::read_to_string(dir.join(wmra_report::PAGE)).expect("page");
    assert!(page.contains("](fig12_torques_demo.png)"));
    assert!(page.contains(&format!("{:.4}", peak1)));
    assert!(page.contains("**Verdict:**"));
    assert!(page.contains("](fig13_track_round_chair.png)"));
    assert!(page.contains("](fig13b_rail_reach.png)"));
    assert!(page.contains("The floor is not reached"), "floor verdict");
    assert!(
        page.contains("the tool ends 200.00 µm from the goal"),
        "corner run"
    );
    let fnum = n.future.as_ref().expect("future numbers");
    assert_relative_eq!(fnum.rows[3].ratio_to_fixed, 1.184 / 0.0175);
    assert_eq!(fnum.rows[3].mouth_from, Some([0.079, 0.183]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn inconsistent_traces_are_refused() {
    let mut r = report();
    r.scenarios[0].planned.tau.pop();
    let dir = std::env::temp_dir().join(format!("wmra-report-bad-{}", std::process::id()));
    let err = wmra_report::write(&dir, &r, &mut |_: &str| {}).expect_err("refused");
    assert!(
        matches!(err, ReportError::Input { ref message, .. } if message.contains("tau")),
        "{err}"
    );
    let mut r = report();
    r.scenarios[0].key = "no spaces".to_string();
    assert!(r.validate().is_err());
    assert!(!dir.exists(), "nothing written for refused input");
}
