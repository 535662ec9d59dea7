//! The plan history on disk (`history_dir`): every PlanResult a planner publishes is appended,
//! length-delimited protobuf, to `<dir>/<run>.<name>.plans` by a writer thread (each record
//! synced), and read back when the planner starts, so that a restarted planner serves the
//! same `plan/history/<name>` and answers a repeated Admission identically. A record cut
//! short by a crash is dropped (and the file truncated to the last whole record).

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Sender};
use std::thread::JoinHandle;

use prost::Message;
use wmra_proto::v1;

/// The file of one planner of one run.
pub fn path(dir: &Path, run: &str, name: &str) -> PathBuf {
    dir.join(format!("{run}.{name}.plans"))
}

/// Read every whole record of `file` (a missing file has none); the byte length they span.
fn read_records(file: &Path) -> io::Result<(Vec<v1::PlanResult>, u64)> {
    let mut bytes = Vec::new();
    match File::open(file) {
        Ok(mut f) => {
            f.read_to_end(&mut bytes)?;
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(e) => return Err(e),
    }
    let mut out = Vec::new();
    let mut buf = &bytes[..];
    let mut good = 0u64;
    while !buf.is_empty() {
        match v1::PlanResult::decode_length_delimited(&mut buf) {
            Ok(r) => {
                out.push(r);
                good = (bytes.len() - buf.len()) as u64;
            }
            Err(_) => break,
        }
    }
    Ok((out, good))
}

/// The history file being written.
#[derive(Debug)]
pub struct HistoryFile {
    path: PathBuf,
    tx: Option<Sender<Vec<u8>>>,
    thread: Option<JoinHandle<io::Result<()>>>,
}

impl HistoryFile {
    /// Open (create) the file, returning it and the results it already holds.
    pub fn open(dir: &Path, run: &str, name: &str) -> io::Result<(Self, Vec<v1::PlanResult>)> {
        std::fs::create_dir_all(dir)?;
        let path = path(dir, run, name);
        let (records, good) = read_records(&path)?;
        let mut f = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)?;
        f.set_len(good)?;
        let f = {
            use std::io::Seek;
            f.seek(io::SeekFrom::End(0))?;
            f
        };
        let (tx, rx) = channel::<Vec<u8>>();
        let thread = std::thread::Builder::new()
            .name("wmra-plan-history".into())
            .spawn(move || {
                let mut f = f;
                while let Ok(rec) = rx.recv() {
                    f.write_all(&rec)?;
                    f.sync_data()?;
                }
                Ok(())
            })?;
        Ok((
            Self {
                path,
                tx: Some(tx),
                thread: Some(thread),
            },
            records,
        ))
    }

    /// Append a result (written and synced by the writer thread; never blocks).
    pub fn append(&self, r: &v1::PlanResult) -> io::Result<()> {
        match &self.tx {
            Some(tx) => tx.send(r.encode_length_delimited_to_vec()).map_err(|_| {
                io::Error::other(format!(
                    "the writer of {} has stopped (an earlier write failed)",
                    self.path.display()
                ))
            }),
            None => Ok(()),
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for HistoryFile {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            if let Ok(Err(e)) = t.join() {
                tracing::warn!("plan history {}: {e}", self.path.display());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(id: u64) -> v1::PlanResult {
        v1::PlanResult {
            header: Some(wmra_proto::header_in("planner/x", 3)),
            goal_id: id,
            step: id * 10,
            outcome: Some(v1::plan_result::Outcome::Rejected(v1::Rejection {
                code: "out_of_reach".into(),
                reason: "far".into(),
            })),
            info: None,
        }
    }

    #[test]
    fn results_survive_a_restart_and_a_torn_tail_is_dropped() {
        let dir = std::env::temp_dir().join(format!("wmra-history-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        {
            let (h, old) = HistoryFile::open(&dir, "r", "x").expect("open");
            assert!(old.is_empty());
            h.append(&result(1)).expect("append");
            h.append(&result(2)).expect("append");
        }
        // A crash in the middle of a third record.
        let p = path(&dir, "r", "x");
        let mut f = OpenOptions::new().append(true).open(&p).expect("open");
        let torn = result(3).encode_length_delimited_to_vec();
        f.write_all(&torn[..torn.len() / 2]).expect("write");
        drop(f);
        let (h, old) = HistoryFile::open(&dir, "r", "x").expect("reopen");
        assert_eq!(old, vec![result(1), result(2)]);
        h.append(&result(4)).expect("append");
        drop(h);
        let (_, again) = HistoryFile::open(&dir, "r", "x").expect("reopen");
        assert_eq!(again, vec![result(1), result(2), result(4)]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
