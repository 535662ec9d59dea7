//! The fuzz driver's short form (the long form, 10^6 inputs per target, is `wmra fuzz` in
//! release; BENCHMARKS.md): every target, a few thousand inputs each, no panic, no hang, and
//! the structure-aware inputs reach past every decoder. Also the driver itself: a panicking
//! target is counted and its input saved, a hanging one is stopped and named, and a seed gives
//! the same inputs every time. (Its own test binary: the driver installs a panic hook.)

use std::time::Duration;

use rand::SeedableRng;
use wmra::fuzz::{self, targets, FuzzArgs, FuzzError};

fn args(execs: u64, out: &str) -> FuzzArgs {
    FuzzArgs {
        targets: Vec::new(),
        execs,
        seed: 7,
        timeout_ms: 10_000,
        out: std::env::temp_dir().join(format!("wmra-fuzz-{out}-{}", std::process::id())),
        list: false,
        replay: None,
    }
}

#[test]
fn every_target_short_form_no_panic_no_hang_and_inputs_reach_the_validators() {
    let execs: u64 = std::env::var("WMRA_FUZZ_EXECS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let report = fuzz::run(&args(execs, "short")).expect("no hang");
    let names: Vec<&str> = report.targets.iter().map(|t| t.target.as_str()).collect();
    for want in [
        "goal",
        "admission",
        "plan_result",
        "trajectory",
        "joint_state",
        "torque_command",
        "event",
        "clock_status",
        "clock_control",
        "planner_info",
        "params_planner",
        "params_dynamics",
        "params_plant",
        "params_bridge",
        "model_file",
        "sweep_file",
        "model_line",
    ] {
        assert!(names.contains(&want), "target {want} missing: {names:?}");
    }
    for t in &report.targets {
        assert_eq!(t.execs, execs, "{}", t.target);
        assert_eq!(t.panics, 0, "{}: {:?}", t.target, t.first_panic);
        // Some inputs pass the validator and some are refused: the generator covers both.
        assert!(
            t.accepted > 0 && t.accepted < t.execs,
            "{}: {} of {} accepted",
            t.target,
            t.accepted,
            t.execs
        );
        eprintln!(
            "{:16} {:>8} inputs {:>8.0}/s accepted {:>6} slowest {:.1} ms",
            t.target, t.execs, t.execs_per_s, t.accepted, t.slowest_ms
        );
    }
    assert_eq!(report.panics, 0);
    assert!(report.saved.is_empty());
}

#[test]
fn the_driver_counts_panics_saves_their_inputs_and_stops_a_hang() {
    let a = args(200, "driver");
    let panicky = targets::Target {
        name: "panicky",
        kind: targets::Kind::Proto,
        seeds: vec![vec![1, 2, 3]],
        check: Box::new(|b| {
            assert!(b.len() != 3, "three bytes");
            true
        }),
    };
    let report = fuzz::run_targets(vec![panicky], &a).expect("no hang");
    let t = &report.targets[0];
    assert!(t.panics > 0 && t.panics < t.execs, "{t:?}");
    assert!(
        t.first_panic
            .as_deref()
            .unwrap_or("")
            .contains("three bytes"),
        "{t:?}"
    );
    assert!(!report.saved.is_empty());
    for p in &report.saved {
        assert_eq!(std::fs::read(p).expect("saved").len(), 3, "{}", p.display());
    }

    let mut slow = args(50, "hang");
    slow.timeout_ms = 100;
    let hangs = targets::Target {
        name: "hangs",
        kind: targets::Kind::Json,
        seeds: vec![b"{}".to_vec()],
        check: Box::new(|_| {
            std::thread::sleep(Duration::from_secs(2));
            true
        }),
    };
    let started = std::time::Instant::now();
    match fuzz::run_targets(vec![hangs], &slow) {
        Err(FuzzError::Hang {
            target,
            index,
            saved,
            ..
        }) => {
            assert_eq!((target.as_str(), index), ("hangs", 0));
            assert!(std::path::Path::new(&saved).exists(), "{saved}");
        }
        other => panic!("expected a hang, got {other:?}"),
    }
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "stopped at the bound"
    );
}

#[test]
fn the_same_seed_gives_the_same_inputs() {
    let model = wmra_model::Model::default();
    for t in targets::all(&model).expect("targets") {
        let gen = |seed| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            (0..200)
                .map(|_| fuzz::generate(&mut rng, t.kind, &t.seeds))
                .collect::<Vec<_>>()
        };
        assert_eq!(gen(3), gen(3), "{}", t.name);
        assert_ne!(gen(3), gen(4), "{}", t.name);
    }
}
