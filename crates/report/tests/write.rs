//! `wmra_report::write` on a small synthetic report: every file is written, the numbers are
//! the traces', and inconsistent input is refused.

use approx::assert_relative_eq;
use wmra_model::dynamics::inverse_dynamics;
use wmra_model::kinematics::tool_position;
use wmra_model::trajectory::Trajectory;
use wmra_model::workspace::{self, WorkspaceSettings};
use wmra_model::{Model, Range, Vector3, Vector4};
use wmra_report::{
    Comparison, Param, PointCheck, Report, ReportError, Scenario, SimRun, Trace, Workspace,
};

fn cubic_trace(model: &Model, q0: Vector4<f64>, qf: Vector4<f64>, tf: f64, dt: f64) -> Trace {
    let traj = Trajectory::cubic(0.0, q0, qf, tf).expect("cubic");
    let mut tr = Trace::default();
    let n = (tf / dt).round() as usize;
    for k in 0..=n {
        let t = k as f64 * dt;
        let s = traj.sample(t);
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
    // 7 shared figures + Fig. 11 and 12 for the one scenario + the comparison, PNG and SVG,
    // then numbers.json and report.md.
    assert_eq!(written.files.len(), 2 * 10 + 2);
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
