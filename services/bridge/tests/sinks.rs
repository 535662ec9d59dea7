//! The Rerun sinks from the flags, and a viewer that is not there: the run still ends.

mod common;

use std::time::{Duration, Instant};

use clap::Parser;
use common::*;
use wmra_bridge::{open_rerun, Args, Params, RerunSink, APP_ID, DEFAULT_VIEWER_URL};

#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    args: Args,
}

fn parse(argv: &[&str]) -> Result<Args, clap::Error> {
    Cli::try_parse_from(std::iter::once("wmra-bridge").chain(argv.iter().copied())).map(|c| c.args)
}

#[test]
fn flags_choose_the_sink() {
    let a = parse(&["--connect-viewer"]).expect("parses");
    assert_eq!(
        a.rerun_sink(),
        RerunSink::Connect(DEFAULT_VIEWER_URL.into())
    );
    assert_eq!(DEFAULT_VIEWER_URL, "rerun+http://127.0.0.1:9876/proxy");
    let a = parse(&["--connect-viewer", "rerun+http://10.0.0.2:9876/proxy"]).expect("parses");
    assert_eq!(
        a.rerun_sink(),
        RerunSink::Connect("rerun+http://10.0.0.2:9876/proxy".into())
    );
    let a = parse(&["--save", "x.rrd", "--every", "3", "--record", "r.jsonl"]).expect("parses");
    assert_eq!(a.rerun_sink(), RerunSink::Save("x.rrd".into()));
    assert_eq!(a.every, Some(3));
    assert_eq!(
        parse(&["--spawn"]).expect("parses").rerun_sink(),
        RerunSink::Spawn
    );
    assert_eq!(parse(&[]).expect("parses").rerun_sink(), RerunSink::None);
    // Zenoh's -e/--connect stays Zenoh's.
    let a = parse(&["-e", "tcp/127.0.0.1:7447"]).expect("parses");
    assert_eq!(
        a.service.zenoh.connect,
        vec!["tcp/127.0.0.1:7447".to_string()]
    );
    assert_eq!(a.rerun_sink(), RerunSink::None);
    assert!(parse(&["--save", "x.rrd", "--spawn"]).is_err());
    assert!(parse(&["--save", "x.rrd", "--connect-viewer"]).is_err());
    let e = parse(&["--every", "0"])
        .expect("parses")
        .into_config()
        .expect_err("every = 0");
    assert!(e.to_string().contains("every"), "{e}");
}

#[test]
fn an_absent_viewer_is_refused_up_front() {
    let port = wmra_bus::free_local_ports(1).expect("port")[0];
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let e = open_rerun(&RerunSink::Connect(url), APP_ID).expect_err("nobody listens");
    let text = format!("{e:#}");
    assert!(text.contains("--connect-viewer"), "{text}");
    assert!(text.contains("no Rerun viewer listens"), "{text}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stuck_sink_does_not_hold_the_run_or_the_recording() {
    let rec = rerun::RecordingStreamBuilder::new("wmra_test")
        .buffered()
        .expect("stream");
    // A sink that takes the stream's first messages and then never returns (a viewer that
    // hangs, a blocked disk).
    let calls = std::sync::atomic::AtomicUsize::new(0);
    rec.set_sink(Box::new(rerun::sink::CallbackSink::new(move |_| {
        if calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed) >= 2 {
            std::thread::sleep(Duration::from_secs(3600));
        }
    })));
    let mut rig = Rig::new("bridge-stuck").await;
    let tmp_path = TempFile::new("stuck.jsonl");
    let path = tmp_path.path();
    let params = Params {
        every: 1,
        workspace: false,
        history_timeout: 0.0,
        flush_timeout: 0.5,
        stall_timeout: 0.5,
        queue: 4,
        ..Params::default()
    };
    let cfg = rig.config(params, Some(path.clone()));
    let t0 = Instant::now();
    let h = rig.start(cfg, Some(rec)).await;
    for k in 0..300 {
        rig.put_state(&state(&rig, k)).await;
        rig.put_torque(&torque(&rig, k)).await;
    }
    rig.finished(299, 0.299).await;
    let summary = within("bridge run", h).await.expect("join").expect("run");
    assert_eq!(summary.steps_written, 300);
    // The logging thread did its part before the sink got stuck on closing.
    assert_eq!(summary.telemetry.steps, 300, "{summary:?}");
    let text = std::fs::read_to_string(&path).expect("read");
    assert_eq!(text.lines().count(), 300);
    assert!(
        t0.elapsed() < Duration::from_secs(19),
        "took {:?}",
        t0.elapsed()
    );
}
