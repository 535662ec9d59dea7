//! Deterministic fault injection: `wmra chaos examples/faults.toml` (13 faults: dropped,
//! delayed and corrupt messages, pauses, and a kill and restart of every service) run twice:
//! both records are identical to the undisturbed run's (`wmra diff`), and the same faults are
//! heard as `fault_injected` Events at the same steps.

mod common;

use std::path::Path;
use std::time::Duration;

use common::scratch;
use wmra_sim::embedded::{self, RunOptions};

fn chaos(dir: &Path, name: &str, params: &Path) -> (String, std::path::PathBuf) {
    let record = dir.join(format!("{name}.jsonl"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/faults.toml");
    let out = common::wmra()
        .arg("chaos")
        .arg(&script)
        .args(["--duration", "1.5", "--timeout", "240", "--record"])
        .arg(&record)
        .arg("--plant-params")
        .arg(params)
        .arg("--dir")
        .arg(dir.join(name))
        .output()
        .expect("wmra chaos runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "wmra chaos {name}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (stdout, record)
}

fn diff(a: &Path, b: &Path) {
    let out = common::wmra()
        .arg("diff")
        .arg(a)
        .arg(b)
        .output()
        .expect("diff");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_fault_script_replays_to_the_same_record_twice() {
    let dir = scratch("chaos");
    let reference = dir.join("reference.jsonl");
    let mut o = RunOptions::new([0.20, 0.30, 0.25]);
    o.duration = Some(1.5);
    o.record = Some(reference.clone());
    o.run_id = "t-chaos-ref".into();
    let report = tokio::time::timeout(Duration::from_secs(300), embedded::run(o))
        .await
        .expect("in time")
        .expect("reference run");
    assert!(report.outcome.success, "{}", report.outcome.reason);
    // A short peer_timeout: a dropped message is re-sent after 0.2 s (not part of the physics).
    let params = dir.join("plant.toml");
    std::fs::write(&params, "peer_timeout = 0.2\n").expect("params");

    let (a_out, a) = chaos(&dir, "a", &params);
    let (b_out, b) = chaos(&dir, "b", &params);
    diff(&reference, &a);
    diff(&reference, &b);
    let faults = |out: &str| {
        out.lines()
            .filter(|l| l.starts_with("fault_injected"))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    let (fa, fb) = (faults(&a_out), faults(&b_out));
    assert_eq!(fa, fb, "the same faults at the same steps");
    assert_eq!(fa.len(), 13, "every fault is an Event: {fa:#?}");
    // 8 by the driver (corrupt payloads, pauses, kills), 5 by the plant (drops, delays).
    assert!(
        a_out.contains("8 driver faults injected (0 not reached)"),
        "{a_out}"
    );
    println!("{}", fa.join("\n"));
}
