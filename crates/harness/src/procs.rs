//! Service processes on loopback: a full mesh of explicit endpoints (multicast scouting off),
//! each child killed when dropped. Used by `wmra bench lockstep` and the integration tests.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// A child process, killed on drop.
#[derive(Debug)]
pub struct Proc {
    /// Subcommand it runs.
    pub name: String,
    /// The process.
    pub child: Child,
}

impl Proc {
    /// Kill it and reap it (a blocking wait: async code uses [`Proc::stop`]).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
    /// Kill it and reap it from async code without blocking the runtime: `try_wait` every
    /// 10 ms, up to `within`. The error names the process.
    pub async fn stop(&mut self, within: Duration) -> anyhow::Result<std::process::ExitStatus> {
        let pid = self.child.id();
        // Fails only when it has exited already; try_wait then returns its status.
        let _ = self.child.kill();
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let status = self.child.try_wait().map_err(|e| {
                anyhow::anyhow!("waiting for `wmra {}` (pid {pid}) to exit: {e}", self.name)
            })?;
            if let Some(s) = status {
                return Ok(s);
            }
            if tokio::time::Instant::now() >= deadline {
                anyhow::bail!(
                    "`wmra {}` (pid {pid}) had not exited {within:?} after it was killed",
                    self.name
                );
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    /// Wait (from async code) for it to exit by itself, up to `within`; past that it is killed
    /// and the error names it and the bound.
    pub async fn wait_exit(
        &mut self,
        within: Duration,
    ) -> anyhow::Result<std::process::ExitStatus> {
        let pid = self.child.id();
        let deadline = tokio::time::Instant::now() + within;
        loop {
            if let Some(s) = self.child.try_wait().map_err(|e| {
                anyhow::anyhow!("waiting for `wmra {}` (pid {pid}) to exit: {e}", self.name)
            })? {
                return Ok(s);
            }
            if tokio::time::Instant::now() >= deadline {
                self.stop(Duration::from_secs(10)).await?;
                anyhow::bail!(
                    "`wmra {}` (pid {pid}) did not exit by itself within {within:?}: killed",
                    self.name
                );
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    /// Wait for it to exit, up to `t`; kill it then (returns None). Blocks the thread: for
    /// synchronous code (async code uses [`Proc::stop`]).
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
    /// Kills and reaps (a blocking wait: async code stops its processes with [`Proc::stop`]
    /// first, which leaves nothing to wait for here).
    fn drop(&mut self) {
        self.kill();
    }
}

/// How the members of a [`Mesh`] reach each other on this host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Link {
    /// TCP on 127.0.0.1.
    #[default]
    Tcp,
    /// Unix-domain stream sockets (`unixsock-stream/<path>`).
    Unix,
}

/// Loopback endpoints for `n` members of one run: member i listens on its own port (or
/// socket) and connects to every other (peers retry, so start order does not matter).
#[derive(Debug, Clone)]
pub struct Mesh {
    /// Run id.
    pub run: String,
    /// One port per member (also names the member's unix socket).
    pub ports: Vec<u16>,
    /// The `wmra` executable.
    pub exe: PathBuf,
    /// `RUST_LOG` of the children.
    pub rust_log: String,
    /// The link kind.
    pub link: Link,
    /// A Zenoh config file every member loads (e.g. deploy/same-host.json5).
    pub config: Option<PathBuf>,
    /// `--worker-threads` of every member.
    pub worker_threads: Option<u16>,
}

impl Mesh {
    /// Allocate the ports.
    pub fn new(exe: &Path, run: &str, n: usize) -> std::io::Result<Self> {
        Ok(Self {
            run: run.to_string(),
            ports: wmra_bus::free_local_ports(n)?,
            exe: exe.to_path_buf(),
            rust_log: "info,zenoh=warn".into(),
            link: Link::Tcp,
            config: None,
            worker_threads: None,
        })
    }
    /// The endpoint member i listens on.
    pub fn endpoint(&self, i: usize) -> String {
        match self.link {
            Link::Tcp => wmra_bus::tcp_local(self.ports[i]),
            Link::Unix => format!(
                "unixsock-stream/{}",
                std::env::temp_dir()
                    .join(format!("wmra-{}-{}.sock", self.run, self.ports[i]))
                    .display()
            ),
        }
    }
    /// Zenoh flags of member i, connecting to every other member.
    pub fn flags(&self, i: usize) -> Vec<String> {
        let others: Vec<usize> = (0..self.ports.len()).filter(|j| *j != i).collect();
        self.flags_to(i, &others)
    }
    /// Zenoh flags of member i, connecting only to the members `connect`.
    pub fn flags_to(&self, i: usize, connect: &[usize]) -> Vec<String> {
        let mut v = vec![
            "--run".to_string(),
            self.run.clone(),
            "--mode".into(),
            "peer".into(),
            "--no-multicast-scouting".into(),
            "-l".into(),
            self.endpoint(i),
        ];
        if let Some(c) = &self.config {
            v.push("--config".into());
            v.push(c.display().to_string());
        }
        for j in connect {
            v.push("-e".into());
            v.push(self.endpoint(*j));
        }
        v
    }
    /// `ZenohArgs` of member i (a session opened in this process).
    pub fn args(&self, i: usize) -> wmra_bus::ZenohArgs {
        let mut a = wmra_bus::ZenohArgs::loopback(
            &self.run,
            vec![self.endpoint(i)],
            (0..self.ports.len())
                .filter(|j| *j != i)
                .map(|j| self.endpoint(j))
                .collect(),
        );
        a.config = self.config.clone();
        a
    }
    /// Start `wmra <subcommand...> <flags of member i> <extra>`, output to `log/<name>-i.log`
    /// (or discarded when `log` is None).
    pub fn spawn(
        &self,
        i: usize,
        subcommand: &[&str],
        extra: &[&str],
        log: Option<&Path>,
    ) -> std::io::Result<Proc> {
        self.spawn_with(i, subcommand, self.flags(i), extra, log)
    }

    /// As [`Mesh::spawn`] with the given Zenoh flags.
    pub fn spawn_with(
        &self,
        i: usize,
        subcommand: &[&str],
        flags: Vec<String>,
        extra: &[&str],
        log: Option<&Path>,
    ) -> std::io::Result<Proc> {
        let name = subcommand.join("-");
        let (out, err) = match log {
            Some(dir) => {
                let f = std::fs::File::create(dir.join(format!("{name}-{i}.log")))?;
                (Stdio::from(f.try_clone()?), Stdio::from(f))
            }
            None => (Stdio::null(), Stdio::null()),
        };
        let workers = self
            .worker_threads
            .map(|n| ["--worker-threads".to_string(), n.to_string()]);
        let child = Command::new(&self.exe)
            .args(subcommand)
            .args(flags)
            .args(workers.iter().flatten())
            .args(extra)
            .env("RUST_LOG", &self.rust_log)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()?;
        Ok(Proc { name, child })
    }
}
