//! `wmra run` with a service that cannot start ends at once with that service's own error and
//! a non-zero status: a record path that cannot be created (the bridge), a Rerun viewer nobody
//! listens on (`--connect`), service parameters out of bounds (the plant). Each on the bus
//! (all four services in one process over Zenoh) and, where it applies, fused. The measured
//! times to the error are in BENCHMARKS.md; here the bound is the run's own startup wait
//! (30 s), which the error must beat by far.

mod common;

use std::time::{Duration, Instant};

use common::{scratch, wmra};

/// Run `wmra run` with `extra`, expect a failure whose stderr holds every one of `needles`,
/// and return how long it took.
fn fails_with(extra: &[&str], needles: &[&str]) -> Duration {
    let started = Instant::now();
    let out = wmra()
        .args(["run", "--goal", "0.20,0.30,0.25", "--duration", "0.5"])
        .args(["--timeout", "60"])
        .args(extra)
        .output()
        .expect("wmra run");
    let took = started.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{extra:?}: exit 0\n{err}");
    assert_eq!(out.status.code(), Some(2), "{extra:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{extra:?}: {n:?} not in the error:\n{err}");
    }
    assert!(
        !err.contains("startup_timeout") && !err.contains("did not come up"),
        "{extra:?}: the symptom, not the cause:\n{err}"
    );
    took
}

#[test]
fn an_unwritable_record_is_the_bridges_error_at_once() {
    for extra in [&[][..], &["--fused"][..]] {
        let mut args = extra.to_vec();
        args.extend(["--record", "/no/such/dir/run.jsonl"]);
        let took = fails_with(&args, &["--record /no/such/dir/run.jsonl"]);
        assert!(took < Duration::from_secs(15), "{args:?}: {took:?}");
        eprintln!("{args:?}: error after {:.3} s", took.as_secs_f64());
    }
}

#[test]
fn an_unreachable_viewer_is_refused_at_once() {
    // A port nobody listens on.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let took = fails_with(&["--connect", &url], &["no Rerun viewer listens"]);
    assert!(took < Duration::from_secs(15), "{took:?}");
}

#[test]
fn parameters_out_of_bounds_name_the_field_before_anything_runs() {
    let dir = scratch("run-errors-params");
    let p = dir.join("plant.toml");
    std::fs::write(&p, "dt = -1.0\n").expect("write");
    let ps = p.to_string_lossy().to_string();
    for extra in [&[][..], &["--fused"][..]] {
        let mut args = extra.to_vec();
        args.extend(["--plant-params", &ps]);
        let took = fails_with(&args, &["dt"]);
        assert!(took < Duration::from_secs(15), "{args:?}: {took:?}");
    }
}

#[test]
fn flags_out_of_bounds_are_clap_errors_naming_the_flag_and_its_bound() {
    fails_with(&["--every", "0"], &["--every", "0 is not in 1.."]);
    // `fails_with` sets --duration and --timeout itself.
    for (flag, value, bound) in [
        ("--timeout", "1e300", "1e300 must be in (0, 31536000]"),
        ("--timeout", "nan", "nan must be in (0, 31536000]"),
        ("--duration", "4000", "4000 must be in (0, 3600]"),
    ] {
        let out = wmra()
            .args(["run", "--goal", "0.20,0.30,0.25", flag, value])
            .output()
            .expect("wmra run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(
            err.contains(flag) && err.contains(bound),
            "{flag} {value}:\n{err}"
        );
    }
}
