//! Shared helpers of the root integration tests: scratch folders, service processes on
//! loopback (explicit endpoints, multicast scouting off), reading records.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use wmra_bridge::Line;

/// A fresh scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wmra-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The wmra binary built for these tests.
pub fn wmra() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wmra"))
}

/// Parse a JSONL record.
pub fn read_record(path: &Path) -> Vec<Line> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    wmra_bridge::parse_lines(&text).expect("record parses")
}

/// A child process killed on drop.
pub struct Proc {
    pub name: String,
    pub child: Child,
}

impl Proc {
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
    /// Wait for exit with a bound; kill on timeout.
    pub fn wait_timeout(&mut self, t: Duration) -> Option<std::process::ExitStatus> {
        let deadline = std::time::Instant::now() + t;
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            if std::time::Instant::now() > deadline {
                self.kill();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Loopback endpoints for a set of processes forming a full mesh.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub run: String,
    pub ports: Vec<u16>,
}

impl Mesh {
    pub fn new(run: &str, n: usize) -> Self {
        Self {
            run: run.to_string(),
            ports: wmra_bus::free_local_ports(n).expect("ports"),
        }
    }
    /// Zenoh flags for member i: listen on its port, connect to all the others that exist
    /// (peers retry connecting, so start order does not matter).
    pub fn flags(&self, i: usize) -> Vec<String> {
        let mut v = vec![
            "--run".to_string(),
            self.run.clone(),
            "--mode".into(),
            "peer".into(),
            "--no-multicast-scouting".into(),
            "-l".into(),
            wmra_bus::tcp_local(self.ports[i]),
        ];
        for (j, p) in self.ports.iter().enumerate() {
            if j != i {
                v.push("-e".into());
                v.push(wmra_bus::tcp_local(*p));
            }
        }
        v
    }
    /// ZenohArgs for member i (a test's own session).
    pub fn args(&self, i: usize) -> wmra_bus::ZenohArgs {
        wmra_bus::ZenohArgs::loopback(
            &self.run,
            vec![wmra_bus::tcp_local(self.ports[i])],
            self.ports
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, p)| wmra_bus::tcp_local(*p))
                .collect(),
        )
    }
    /// Start `wmra <service> <flags of member i> <extra>`.
    pub fn spawn(&self, i: usize, service: &str, extra: &[&str], log: &Path) -> Proc {
        let out = std::fs::File::create(log.join(format!("{service}-{i}.log"))).expect("log");
        let child = wmra()
            .arg(service)
            .args(self.flags(i))
            .args(extra)
            .env("RUST_LOG", "info,zenoh=warn")
            .stdin(Stdio::null())
            .stdout(out.try_clone().expect("log"))
            .stderr(out)
            .spawn()
            .expect("spawn wmra");
        Proc {
            name: service.to_string(),
            child,
        }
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
