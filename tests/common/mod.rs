//! Shared helpers of the root integration tests: scratch folders, service processes on
//! loopback (`wmra_harness::procs`), reading and comparing records.

#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

use wmra_bridge::Line;
pub use wmra_harness::procs::Proc;

#[allow(unused_imports)]
pub use wmra_testkit::scratch;

/// The flags of `wmra goal` for goal 1 to `goal` (m), admitted at step 0, with `duration` (s)
/// when given, waiting at most 240 s for its end.
pub fn goal_flags(goal: [f64; 3], duration: Option<f64>) -> Vec<String> {
    let mut f = vec![format!("{},{},{}", goal[0], goal[1], goal[2])];
    if let Some(d) = duration {
        f.extend(["--duration".to_string(), d.to_string()]);
    }
    f.extend(["--start-time", "0", "--id", "1", "--wait", "240"].map(String::from));
    f
}

/// `v` as the `&str` slice a spawn takes.
pub fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// Run `cmd` to its end, its output captured, waiting at most `within`: past it the command is
/// killed and the test fails naming `what` and the bound.
pub fn output_within(
    cmd: &mut Command,
    within: std::time::Duration,
    what: &str,
) -> std::process::Output {
    use std::io::Read as _;
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{what} did not start: {e}"));
    let drain = |pipe: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = drain(child.stdout.take().map(|p| Box::new(p) as _));
    let err = drain(child.stderr.take().map(|p| Box::new(p) as _));
    let deadline = std::time::Instant::now() + within;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap_or_else(|e| panic!("{what}: {e}")) {
            break s;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not end within {within:?}: killed");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    std::process::Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    }
}

/// The stdout of a command that must have exited 0 (else a panic with both its outputs).
pub fn ok_stdout(o: &std::process::Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what} failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The wmra binary built for these tests.
pub fn wmra() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wmra"))
}

/// `p` exits by itself, with status 0, within `within` (logs in `dir`).
pub fn assert_exits_ok(p: &mut Proc, within: std::time::Duration, dir: &Path) {
    let status = p.wait_timeout(within);
    assert!(
        status.is_some_and(|s| s.success()),
        "{} did not exit 0 within {within:?}, logs in {}",
        p.name,
        dir.display()
    );
}

/// Parse a JSONL record.
pub fn read_record(path: &Path) -> Vec<Line> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    wmra_bridge::parse_lines(&text).expect("record parses")
}

/// A mesh of `n` members running the test binary.
pub struct Mesh(pub wmra_harness::procs::Mesh);

impl Mesh {
    pub fn new(run: &str, n: usize) -> Self {
        Self(
            wmra_harness::procs::Mesh::new(Path::new(env!("CARGO_BIN_EXE_wmra")), run, n)
                .expect("ports"),
        )
    }
    pub fn args(&self, i: usize) -> wmra_bus::ZenohArgs {
        self.0.args(i)
    }
    /// Start `wmra <service> ...` as member i, logging into `log`.
    pub fn spawn(&self, i: usize, service: &str, extra: &[&str], log: &Path) -> Proc {
        self.0
            .spawn(i, &[service], extra, Some(log))
            .expect("spawn wmra")
    }
}

/// Assert two records are identical bit for bit.
pub fn assert_bit_identical(a: &[Line], b: &[Line]) {
    assert_eq!(a.len(), b.len(), "records differ in length");
    for (x, y) in a.iter().zip(b) {
        let bits = |l: &Line| {
            let mut v = vec![l.step, l.t.to_bits()];
            v.extend(l.q.iter().chain(&l.qd).chain(&l.tau).map(|f| f.to_bits()));
            v
        };
        assert_eq!(bits(x), bits(y), "step {} differs: {x:?} vs {y:?}", x.step);
    }
}

/// The flags of a plant that runs one goal and ends: it starts on the first goal, finishes at
/// rest, and waits for its recorder first.
pub const PLANT_ONE_GOAL: [&str; 7] = [
    "--start",
    "on-goal",
    "--stop-at-rest",
    "--wait-for",
    "bridge",
    // The goal client sends as soon as the plant is up: on a loaded machine the planner's
    // token may take longer than the default 1 s to reach the plant.
    "--planner-timeout",
    "30",
];

/// `wmra run --fused --goal GOAL --duration DURATION --record PATH`: the reference record of a
/// run over the bus with the same options.
pub fn fused_reference(path: &Path, goal: &str, duration: &str) {
    let out = wmra()
        .args([
            "run",
            "--fused",
            "--goal",
            goal,
            "--duration",
            duration,
            "--record",
        ])
        .arg(path)
        .output()
        .expect("wmra run --fused");
    assert!(
        out.status.success(),
        "wmra run --fused: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `wmra diff reference record` exits 0 (identical bit for bit), and the record is not empty.
pub fn assert_same_record(reference: &Path, record: &Path) {
    let out = wmra()
        .arg("diff")
        .arg(reference)
        .arg(record)
        .output()
        .expect("wmra diff");
    assert!(
        out.status.success(),
        "wmra diff {} {}: {}",
        reference.display(),
        record.display(),
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        !read_record(record).is_empty(),
        "{} is empty",
        record.display()
    );
}
