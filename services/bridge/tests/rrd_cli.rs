//! The `.rrd` file the bridge saves, checked with the Rerun CLI of the matching wheel
//! (`pip install rerun-sdk==0.36.3`): `rerun rrd verify` must accept it and `rerun rrd print`
//! must list the entities, timelines and number of rows expected. Without the CLI the test is
//! skipped loudly, or fails when `CI` is set.

mod common;

use std::process::Command;

use common::*;
use wmra_bridge::{open_rerun, paths, Params, RerunSink, APP_ID};

/// The `rerun` CLI, or `None` (after saying so) when it is not installed.
fn rerun_cli() -> Option<Command> {
    let ok = Command::new("rerun")
        .arg("--version")
        .output()
        .map(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains("0.36"))
        .unwrap_or(false);
    if ok {
        return Some(Command::new("rerun"));
    }
    let hint =
        "the Rerun CLI 0.36 is not on the PATH: install it with `pip install rerun-sdk==0.36.3`";
    if std::env::var_os("CI").is_some() {
        panic!("{hint}");
    }
    eprintln!("SKIPPED rrd_cli: {hint}");
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn saved_rrd_verifies_and_lists_the_run() {
    let Some(_) = rerun_cli() else { return };
    let mut rig = Rig::new("bridge-rrd").await;
    let tmp_file = TempFile::new("run.rrd");
    let file = tmp_file.path();
    let rec = open_rerun(&RerunSink::Save(file.clone()), APP_ID).expect("open rrd");
    let params = Params {
        every: 5,
        workspace: false,
        history_timeout: 0.0,
        ..Params::default()
    };
    let cfg = rig.config(params, None);
    let h = rig.start(cfg, rec).await;
    for k in 0..=22u64 {
        rig.put_state(&state(&rig, k)).await;
        rig.put_torque(&torque(&rig, k)).await;
    }
    rig.finished(22, 0.022).await;
    let summary = within("bridge run", h).await.expect("join").expect("run");
    // 0, 5, 10, 15, 20 and the last step, 22.
    assert_eq!(summary.telemetry.steps, 6, "{summary:?}");

    let out = rerun_cli()
        .expect("cli")
        .args(["rrd", "verify"])
        .arg(&file)
        .output()
        .expect("rerun rrd verify");
    assert!(
        out.status.success(),
        "rrd verify failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    let out = rerun_cli()
        .expect("cli")
        .args(["rrd", "print", "-vv"])
        .arg(&file)
        .output()
        .expect("rerun rrd print");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    for needle in [
        paths::FRAMES[0],
        paths::FRAMES[4],
        paths::TRACK,
        "plots/q/theta1",
        "plots/tau/F4",
        "plots/tau_ff/tau1",
        "events/clock",
        "sim_time",
        "step",
        "Transform3D",
        "Scalars",
    ] {
        assert!(
            text.contains(needle),
            "{needle} not in `rerun rrd print -vv`:\n{text}"
        );
    }
    // The blueprint store carries the SDK's own `log_time`; the bridge's data must not.
    let recording: String = text
        .split("\nChunk(")
        .filter(|chunk| {
            let head = chunk.lines().next().unwrap_or("");
            ["/world", "/plots", "/events"]
                .iter()
                .any(|root| head.contains(&format!(" - {root}")))
        })
        .collect();
    assert!(recording.contains("index_name: sim_time"), "{recording}");
    assert!(recording.contains("index_name: step"), "{recording}");
    assert!(
        !recording.contains("log_time"),
        "a wall-clock timeline leaked into the recording"
    );
    // The number of logged steps, from the chunk headers: `... with N rows (...) - /path - `.
    let rows = |entity: &str| -> usize {
        text.split("\nChunk(")
            .filter(|chunk| chunk.contains("index_name: step"))
            .filter_map(|chunk| {
                let head = chunk.lines().next()?;
                if !head.trim_end().ends_with(&format!("- /{entity} -")) {
                    return None;
                }
                let n = head.split(" with ").nth(1)?.split(' ').next()?;
                n.parse::<usize>().ok()
            })
            .sum()
    };
    assert_eq!(rows(paths::FRAMES[4]), 6);
    assert_eq!(rows("plots/q/theta1"), 6);
}
