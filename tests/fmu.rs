//! The FMI 2.0 units of `wmra fmu` with FMPy as the master (`tools/check_fmu.py`): both FMUs
//! of every example model pass `fmpy.validate_fmu`; `fmpy.simulate_fmu` of the closed loop
//! gives `wmra run --fused`'s record bit for bit (q, q', tau at every communication point); the
//! plant under a PD controller written in Python ends where the same controller over the
//! plant's own step in Rust ends; FMU state get/set, two instances in one process and reset
//! give bit-identical trajectories; bad calls are fmi2Error with the variable and the bound in
//! the master's log.
//!
//! Needs `python3` with the packages of tools/requirements.txt (fmpy) on the PATH: `tools/test`
//! sets them up.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use wmra_model::chain::integrator::{plant_step, ChainState};
use wmra_model::chain::Chain;
use wmra_model::Vector5;

mod common;
#[path = "../crates/model/tests/common/python.rs"]
mod python;

use common::{output_within, scratch, wmra};

/// The longest any one command of these tests may take (a dev build packs and simulates in
/// seconds).
const BOUND: std::time::Duration = std::time::Duration::from_secs(300);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn model_file(name: &str) -> PathBuf {
    repo().join("examples/models").join(name)
}

fn require_fmpy(check: &str) -> bool {
    python::require_imports(Command::new("python3"), "fmpy", check, python::INSTALL_HINT)
}

/// `wmra fmu --out DIR [--model FILE]`: the plant's and the closed loop's FMU.
fn fmus(dir: &Path, model: Option<&Path>) -> (PathBuf, PathBuf) {
    let mut c = wmra();
    c.args(["fmu", "--out"]).arg(dir);
    if let Some(m) = model {
        c.arg("--model").arg(m);
    }
    let out = common::ok_stdout(&output_within(&mut c, BOUND, "wmra fmu"), "wmra fmu");
    let paths: Vec<PathBuf> = out.lines().map(PathBuf::from).collect();
    assert_eq!(
        paths,
        vec![dir.join("wmra_plant.fmu"), dir.join("wmra_closed_loop.fmu")],
        "wmra fmu printed {out:?}"
    );
    (paths[0].clone(), paths[1].clone())
}

/// `tools/check_fmu.py ARGS`: its JSON report.
fn check(args: &[&str]) -> Value {
    let what = format!("tools/check_fmu.py {args:?}");
    let mut c = Command::new("python3");
    c.arg(repo().join("tools/check_fmu.py")).args(args);
    let out = common::ok_stdout(&output_within(&mut c, BOUND, &what), &what);
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("check_fmu.py printed {out:?}: {e}"))
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

#[test]
fn both_fmus_of_every_example_model_pass_fmpys_validation() {
    if !require_fmpy("FMPy validation of the FMUs") {
        return;
    }
    let dir = scratch("fmu-validate");
    let mut all = Vec::new();
    for (name, model) in [
        ("built-in", None),
        ("around-chair", Some(model_file("around-chair.toml"))),
        (
            "around-chair-rail",
            Some(model_file("around-chair-rail.toml")),
        ),
    ] {
        let (plant, closed) = fmus(&dir.join(name), model.as_deref());
        all.push(plant);
        all.push(closed);
    }
    let paths: Vec<&str> = all.iter().map(|p| s(p)).collect();
    let mut args = vec!["validate"];
    args.extend(&paths);
    let report = check(&args);
    for p in &paths {
        assert_eq!(
            report[*p],
            serde_json::json!([]),
            "fmpy.validate_fmu({p}) found problems"
        );
    }
}

/// `wmra run --fused` of `goal` with `flags` recorded, and the closed-loop FMU of `model`
/// simulated by FMPy over the same goal: every row against the record.
fn closed_loop_case(
    name: &str,
    model: Option<&Path>,
    goal: [f64; 3],
    flags: &[&str],
    start: &[&str],
) {
    let dir = scratch(&format!("fmu-closed-{name}"));
    let (_, closed) = fmus(&dir, model);
    let record = dir.join("fused.jsonl");
    let g = format!("--goal={},{},{}", goal[0], goal[1], goal[2]);
    let mut c = wmra();
    c.args(["run", "--fused", &g, "--record", s(&record)])
        .args(flags);
    if let Some(m) = model {
        c.arg("--model").arg(m);
    }
    common::ok_stdout(
        &output_within(&mut c, BOUND, "wmra run --fused"),
        "wmra run --fused",
    );
    // One argument: the goal's x may be negative.
    let goal_arg = format!("--goal={},{},{}", goal[0], goal[1], goal[2]);
    let mut args = vec!["closed-loop", s(&closed), s(&record), &goal_arg];
    let duration = flags
        .iter()
        .position(|f| *f == "--duration")
        .map(|i| flags[i + 1]);
    let zero = "0";
    args.extend(["--duration", duration.unwrap_or(zero)]);
    for st in start {
        args.extend(["--start", st]);
    }
    let r = check(&args);
    eprintln!("{name}: {r}");
    assert_eq!(
        r["mismatches"], 0,
        "{name}: the FMU's rows differ from the record: {r}"
    );
    assert!(r["compared"].as_u64().unwrap_or(0) > 3000, "{name}: {r}");
    assert_eq!(r["held_after_the_end"], true, "{name}: {r}");
    assert_eq!(r["success"], true, "{name}: {r}");
    let lines = r["lines"].as_u64().expect("lines") as f64;
    let done = r["done_from"].as_f64().expect("done");
    assert!(
        (done - lines * 0.001).abs() < 1e-9,
        "{name}: done from {done} s, the record's last line is at {} s",
        (lines - 1.0) * 0.001
    );
}

#[test]
fn the_closed_loop_fmu_under_fmpy_gives_the_fused_record_bit_for_bit() {
    if !require_fmpy("the closed-loop FMU under FMPy against `wmra run --fused`") {
        return;
    }
    closed_loop_case(
        "cubic",
        None,
        [0.20, 0.30, 0.25],
        &["--duration", "1.2"],
        &[],
    );
    closed_loop_case(
        "quintic-manipulability",
        None,
        [0.20, 0.40, 0.22],
        &[
            "--duration",
            "1",
            "--path",
            "quintic",
            "--track-policy",
            "manipulability",
        ],
        &["path=quintic", "track_policy=manipulability"],
    );
    // The shortest duration within the velocity limits, on the track round the chair with the
    // rail (five coordinates).
    closed_loop_case(
        "mouth-rail",
        Some(&model_file("around-chair-rail.toml")),
        [-0.25, 0.15, 0.45],
        &[],
        &[],
    );
}

/// The test's controller over the plant's own step: PD to `q_ref`, held over `periods` control
/// periods, `steps` times; the same arithmetic as tools/check_fmu.py's.
fn own_loop(
    chain: &Chain,
    kp: &[f64],
    kd: &[f64],
    q_ref: &[f64],
    steps: usize,
    periods: usize,
) -> ChainState {
    let p = wmra_plant::Params::default();
    let stops = p.end_stops();
    let mut x = p.initial_state(chain);
    let n = chain.dof();
    for _ in 0..steps {
        let mut tau = Vector5::zeros();
        for i in 0..n {
            tau[i] = kp[i] * (q_ref[i] - x.q[i]) - kd[i] * x.qd[i];
        }
        for _ in 0..periods {
            x = plant_step(chain, &stops, &x, &tau, p.dt, p.substeps).expect("plant step");
        }
    }
    x
}

fn list(v: &[f64]) -> String {
    v.iter().map(f64::to_string).collect::<Vec<_>>().join(",")
}

/// Doubles sent as their IEEE 754 bits.
fn from_bits(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("a list")
        .iter()
        .map(|b| f64::from_bits(b.as_u64().expect("the bits of a double")))
        .collect()
}

#[test]
fn the_plant_fmu_under_a_pd_controller_in_python_ends_where_our_own_loop_ends() {
    if !require_fmpy("the plant FMU driven by FMPy against the plant's own step") {
        return;
    }
    let dir = scratch("fmu-plant");
    for (name, model, periods) in [
        ("built-in", None, 1),
        (
            "around-chair-rail",
            Some(model_file("around-chair-rail.toml")),
            2,
        ),
    ] {
        let chain = Chain::from_optional_file(model.as_deref()).expect("model");
        let n = chain.dof();
        let home = wmra_plant::Params::default().initial_q(&chain);
        let offsets = [0.2, -0.1, 0.2, 0.05, 0.02];
        let q_ref: Vec<f64> = (0..n).map(|i| home[i] + offsets[i]).collect();
        let kp: Vec<f64> = (0..n).map(|i| if i < 3 { 8.0 } else { 300.0 }).collect();
        let kd: Vec<f64> = (0..n).map(|i| if i < 3 { 0.5 } else { 40.0 }).collect();
        let steps = 600;
        let (plant, _) = fmus(&dir.join(name), model.as_deref());
        let periods_arg = periods.to_string();
        let steps_arg = steps.to_string();
        let (kp_s, kd_s, q_s) = (list(&kp), list(&kd), list(&q_ref));
        let r = check(&[
            "plant",
            s(&plant),
            "--steps",
            &steps_arg,
            "--periods",
            &periods_arg,
            "--kp",
            &kp_s,
            "--kd",
            &kd_s,
            "--q-ref",
            &q_s,
        ]);
        let want = own_loop(&chain, &kp, &kd, &q_ref, steps, periods);
        let (q, qd) = (from_bits(&r["q_bits"]), from_bits(&r["qd_bits"]));
        let mut worst = 0.0f64;
        for i in 0..n {
            worst = worst
                .max((q[i] - want.q[i]).abs())
                .max((qd[i] - want.qd[i]).abs());
        }
        eprintln!(
            "{name}: {} communication steps of {periods} dt; largest difference to our own loop \
             {worst:e}; moved {:.4} rad from home on theta1",
            steps,
            want.q[0] - home[0]
        );
        assert!(
            worst <= 1e-12,
            "{name}: the FMU ends {worst} from our own loop: {r}"
        );
        assert!(
            (want.q[0] - home[0]).abs() > 0.05,
            "{name}: the controller did not move the arm"
        );
    }
}

#[test]
fn fmu_state_two_instances_and_reset_give_bit_identical_trajectories() {
    if !require_fmpy("FMU state, instances and reset under FMPy") {
        return;
    }
    let dir = scratch("fmu-state");
    let (plant, closed) = fmus(&dir, None);
    for fmu in [&plant, &closed] {
        let r = check(&["state", s(fmu)]);
        for key in [
            "restored_equals_first_pass",
            "state_run_equals_plain",
            "two_instances_equal_plain",
            "reset_equals_plain",
            "moved",
        ] {
            assert_eq!(r[key], true, "{}: {key}: {r}", fmu.display());
        }
        assert_eq!(r["errors"], serde_json::json!([]), "{}: {r}", fmu.display());
    }
}

#[test]
fn bad_calls_are_fmi_errors_with_the_variable_and_the_bound_in_the_log() {
    if !require_fmpy("the FMUs' answers to bad calls under FMPy") {
        return;
    }
    let dir = scratch("fmu-errors");
    let (plant, closed) = fmus(&dir, None);
    // A goal out of reach: the run ends at once, `done` and not `success`, and the planner's
    // reason reaches the master's log as a warning with debug logging off.
    let r = check(&["rejected", s(&closed), "--goal=1.0,0.2,0.2"]);
    assert_eq!(
        (&r["done"], &r["success"]),
        (&Value::Bool(true), &Value::Bool(false)),
        "{r}"
    );
    let warned = r["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .any(|m| m["status"] == 1 && m["message"].to_string().contains("out_of_reach"));
    assert!(warned, "no warning naming out_of_reach: {r}");
    let r = check(&["errors", s(&plant)]);
    for key in [
        "nan_parameter",
        "fixed_parameter_after_init",
        "step_of_1.5_dt",
        "step_at_another_time",
        "unknown_value_reference",
    ] {
        assert_eq!(r[key], 3, "{key}: fmi2Error expected: {r}");
    }
    assert_eq!(r["a_good_step_after"], 0, "{r}");
    assert_eq!(r["wrong_guid"], "Failed to instantiate model", "{r}");
    let log = r["messages"].to_string();
    for said in [
        "dt = NaN: must be finite",
        "dt is a fixed parameter",
        "must be a whole multiple of dt = 0.001 s",
        "currentCommunicationPoint = 1 s",
        "value reference 100000",
        "is not this FMU's",
    ] {
        assert!(log.contains(said), "the log does not say {said:?}: {log}");
    }
}

#[test]
fn wmra_fmu_refuses_a_missing_model_or_binary_naming_it() {
    let dir = scratch("fmu-refusals");
    let o = output_within(
        wmra().args(["fmu", "--out", s(&dir), "--model", "/no/such/model.toml"]),
        BOUND,
        "wmra fmu --model /no/such/model.toml",
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--model /no/such/model.toml"), "{err}");
    let o = output_within(
        wmra().args(["fmu", "--out", s(&dir), "--lib", "/no/such/lib.so"]),
        BOUND,
        "wmra fmu --lib /no/such/lib.so",
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/no/such/lib.so"), "{err}");
    assert!(
        !dir.join("wmra_plant.fmu").exists(),
        "a refused run left an FMU behind"
    );
}
