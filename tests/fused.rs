//! The fused run (`wmra run --fused`) against the bus: for a set of goals, track policies, path
//! kinds, gains and sub-steps, with and without limits, the fused record is byte-identical to
//! the embedded run's and to four separate processes' (the latter where the plant's model does
//! not depend on the goal: `--ignore-limits` changes the embedded plant's end stops).

mod common;

use std::path::Path;
use std::time::Duration;

use common::{scratch, Mesh};
use wmra_sim::embedded::{self, RunOptions};

struct Case {
    name: &'static str,
    goal: [f64; 3],
    /// `wmra goal` / `wmra run` goal flags.
    flags: &'static [&'static str],
    /// Extra plant / dynamics flags of the processes.
    plant: &'static [&'static str],
    dynamics: &'static [&'static str],
    processes: bool,
}

/// The options `wmra run` builds from the case's flags (the CLI's own parser: the same goal
/// flags go to `wmra goal` for the processes), with the dynamics gains of `--natural-frequency`.
fn options(c: &Case, record: &Path) -> RunOptions {
    use clap::Parser as _;
    let goal = format!("{},{},{}", c.goal[0], c.goal[1], c.goal[2]);
    let mut argv = vec!["wmra", "run", "--goal", goal.as_str()];
    argv.extend_from_slice(c.flags);
    argv.extend_from_slice(c.plant);
    let cli = wmra::cli::Cli::try_parse_from(argv).expect("the case's flags parse");
    let wmra::cli::Command::Run(args) = cli.command else {
        panic!("not a run");
    };
    let mut o = args.options().expect("valid options");
    o.record = Some(record.to_path_buf());
    o.run_id = format!("t-fused-{}", c.name);
    o.timeout = Duration::from_secs(240);
    if let ["--natural-frequency", w] = c.dynamics {
        let g = wmra_dynamics::Gains::critically_damped(w.parse().expect("a number"));
        o.dynamics.set_gains(&g, o.model.dof());
    }
    o
}

const CASES: &[Case] = &[
    Case {
        name: "cubic",
        goal: [0.20, 0.30, 0.25],
        flags: &["--duration", "1.2"],
        plant: &[],
        dynamics: &[],
        processes: true,
    },
    Case {
        name: "auto-quintic",
        goal: [0.15, 0.25, 0.20],
        flags: &["--path", "quintic"],
        plant: &[],
        dynamics: &[],
        processes: true,
    },
    Case {
        name: "manipulability",
        goal: [0.20, 0.40, 0.22],
        flags: &["--duration", "1", "--track-policy", "manipulability"],
        plant: &["--substeps", "2"],
        dynamics: &[],
        processes: true,
    },
    Case {
        name: "fixed-track",
        goal: [0.18, 0.25, 0.20],
        flags: &[
            "--duration",
            "0.8",
            "--track-policy",
            "fixed",
            "--track",
            "0.2",
        ],
        plant: &[],
        dynamics: &["--natural-frequency", "20"],
        processes: true,
    },
    Case {
        name: "via",
        goal: [0.20, 0.30, 0.25],
        flags: &["--duration", "1.5", "--via", "0.18,0.10,0.28"],
        plant: &[],
        dynamics: &[],
        processes: true,
    },
    Case {
        name: "rejected",
        goal: [1.0, 0.2, 0.2],
        flags: &[],
        plant: &[],
        dynamics: &[],
        processes: true,
    },
    Case {
        name: "papers-pos2-no-limits",
        goal: [0.251, 0.645, 0.175],
        flags: &["--duration", "1", "--ignore-limits"],
        plant: &[],
        dynamics: &[],
        processes: false,
    },
];

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn processes(c: &Case, dir: &Path, record: &Path) {
    let mesh = Mesh::new(&format!("t-fused-p-{}", c.name), 5);
    let _planner = mesh.spawn(0, "planner", &[], dir);
    let _dynamics = mesh.spawn(1, "dynamics", c.dynamics, dir);
    let mut bridge = mesh.spawn(
        2,
        "bridge",
        &["--record", record.to_str().expect("utf8")],
        dir,
    );
    let mut plant_args: Vec<&str> = common::PLANT_ONE_GOAL.to_vec();
    plant_args.extend_from_slice(c.plant);
    let _plant = mesh.spawn(3, "plant", &plant_args, dir);
    let flags = common::goal_flags(c.goal, None);
    let mut args = common::strs(&flags);
    args.extend_from_slice(c.flags);
    let mut g = mesh.spawn(4, "goal", &args, dir);
    let _ = g.wait_timeout(Duration::from_secs(240));
    let s = bridge.wait_timeout(Duration::from_secs(60));
    assert!(
        s.is_some_and(|s| s.success()),
        "{}: bridge, logs in {}",
        c.name,
        dir.display()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn fused_records_are_byte_identical_to_the_bus() {
    let dir = scratch("fused");
    for c in CASES {
        let fused = dir.join(format!("{}-fused.jsonl", c.name));
        let bus = dir.join(format!("{}-bus.jsonl", c.name));
        let f = wmra_sim::fused::run(&options(c, &fused)).expect("fused run");
        let e = tokio::time::timeout(Duration::from_secs(240), embedded::run(options(c, &bus)))
            .await
            .expect("in time")
            .expect("embedded run");
        assert_eq!(f.outcome.success, e.outcome.success, "{}", c.name);
        assert_eq!(f.outcome.reason, e.outcome.reason, "{}", c.name);
        assert_eq!(f.outcome.last_step, e.outcome.last_step, "{}", c.name);
        let fb = bytes(&fused);
        assert!(!fb.is_empty(), "{}", c.name);
        assert!(
            fb == bytes(&bus),
            "{}: fused and embedded records differ",
            c.name
        );
        if c.processes {
            // The embedded run on a session per service (a loopback mesh) too.
            let mesh = dir.join(format!("{}-mesh.jsonl", c.name));
            let mut o = options(c, &mesh);
            o.sessions = embedded::Sessions::Mesh;
            let m = tokio::time::timeout(Duration::from_secs(240), embedded::run(o))
                .await
                .expect("in time")
                .expect("embedded run on a mesh");
            assert_eq!(f.outcome.reason, m.outcome.reason, "{}", c.name);
            assert!(
                fb == bytes(&mesh),
                "{}: the shared-session and mesh records differ",
                c.name
            );
            let procs = dir.join(format!("{}-procs.jsonl", c.name));
            processes(c, &dir, &procs);
            assert!(
                fb == bytes(&procs),
                "{}: fused and multi-process records differ (logs in {})",
                c.name,
                dir.display()
            );
        }
        eprintln!(
            "{}: {} steps, {} — identical{}",
            c.name,
            f.recorded_steps,
            if f.outcome.success {
                "reached"
            } else {
                "failed"
            },
            if c.processes {
                " to embedded (shared session and mesh) and processes"
            } else {
                " to embedded"
            }
        );
    }
}

#[test]
fn the_cli_runs_fused_and_refuses_rerun_sinks() {
    let dir = scratch("fused-cli");
    let rec = dir.join("run.jsonl");
    let out = common::wmra()
        .args([
            "run",
            "--fused",
            "--goal",
            "0.2,0.3,0.25",
            "--duration",
            "0.5",
        ])
        .args(["--record", rec.to_str().expect("utf8")])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("reached after"), "{text}");
    assert!(!common::read_record(&rec).is_empty());
    let out = common::wmra()
        .args([
            "run",
            "--fused",
            "--goal",
            "0.2,0.3,0.25",
            "--save",
            "x.rrd",
        ])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--fused"));
}
