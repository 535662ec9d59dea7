//! The JSONL file, written on a thread of its own: the receive loop hands it chunks of lines
//! ([`JsonlFile`] is an `io::Write` that buffers and sends), so neither a slow disk nor an
//! `fsync`-like flush ever runs on the async runtime. [`JsonlFile::finish`] (from a blocking
//! context) writes the rest, flushes and reports the first I/O error of the whole file.
//! [`JsonlFile::append`] reopens a record a killed bridge left: it keeps every complete line,
//! cuts a torn last one, and says where the record stands ([`Existing`]).

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// Bytes gathered before a chunk goes to the writer thread.
const CHUNK: usize = 1 << 16;
/// Chunks in flight before `write` waits for the disk (16 MiB).
const IN_FLIGHT: usize = 256;

enum Cmd {
    Write(Vec<u8>),
    Flush,
}

/// A JSONL file written by a thread of its own.
#[derive(Debug)]
pub struct JsonlFile {
    path: PathBuf,
    buf: Vec<u8>,
    tx: Option<SyncSender<Cmd>>,
    thread: Option<JoinHandle<io::Result<()>>>,
}

impl std::fmt::Debug for Cmd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cmd::Write(b) => write!(f, "Write({} bytes)", b.len()),
            Cmd::Flush => write!(f, "Flush"),
        }
    }
}

/// The complete lines already in a record reopened with [`JsonlFile::append`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Existing {
    /// Lines kept.
    pub lines: u64,
    /// The first step.
    pub first: u64,
    /// The last complete line.
    pub last: crate::Line,
    /// Bytes of a torn last line that were cut off.
    pub cut: u64,
}

/// Where a record's complete lines end: the byte length of the prefix to keep and what it
/// holds. A last line without its newline or that does not parse is torn (a writer killed
/// mid-line) and cut; a bad line before the last, steps that are not contiguous, or lines of
/// another DOF count than the first make the file no record to append to (the error names
/// the line).
pub fn complete_prefix(bytes: &[u8]) -> Result<(usize, Option<Existing>), String> {
    let mut keep = 0usize;
    let mut existing: Option<Existing> = None;
    let mut rest = bytes;
    let mut lineno = 0u64;
    while !rest.is_empty() {
        lineno += 1;
        let Some(nl) = rest.iter().position(|b| *b == b'\n') else {
            break; // torn: no newline
        };
        let text = &rest[..nl];
        let parsed = std::str::from_utf8(text)
            .ok()
            .and_then(|t| serde_json::from_str::<crate::Line>(t).ok());
        let line = match parsed {
            Some(l) => l,
            None if nl + 1 == rest.len() => break, // a torn last line that ends in garbage
            None => return Err(format!("line {lineno} is not a record line")),
        };
        if let Some(e) = &existing {
            if line.dof() != e.last.dof() {
                return Err(format!(
                    "line {lineno} has {} entries per joint vector, the lines before it {}",
                    line.dof(),
                    e.last.dof()
                ));
            }
            if line.step != e.last.step + 1 {
                return Err(format!(
                    "line {lineno} has step {}, expected {} (the steps are not contiguous)",
                    line.step,
                    e.last.step + 1
                ));
            }
        }
        existing = Some(match existing {
            None => Existing {
                lines: 1,
                first: line.step,
                last: line,
                cut: 0,
            },
            Some(e) => Existing {
                lines: e.lines + 1,
                last: line,
                ..e
            },
        });
        keep += nl + 1;
        rest = &rest[nl + 1..];
    }
    let cut = (bytes.len() - keep) as u64;
    Ok((keep, existing.map(|e| Existing { cut, ..e })))
}

impl JsonlFile {
    /// Create (truncate) `path` and start its writer thread.
    pub fn create(path: &Path) -> io::Result<Self> {
        Self::start(path, File::create(path)?)
    }

    /// Reopen `path` to append after its last complete line (cutting a torn one), or create it:
    /// what it already holds, if anything. Its lines must have `dof` entries per joint vector
    /// (the model's DOF count); otherwise the file is left as it is and refused.
    pub fn append(path: &Path, dof: usize) -> io::Result<(Self, Option<Existing>)> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(e),
        };
        let (keep, existing) = complete_prefix(&bytes).map_err(|why| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("{}: cannot append: {why}", path.display()),
            )
        })?;
        if let Some(e) = existing.filter(|e| e.last.dof() != dof) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{}: cannot append: its lines have {} entries per joint vector, the model has {dof} DOF {}",
                    path.display(),
                    e.last.dof(),
                    wmra_proto::check::joint_list(dof)
                ),
            ));
        }
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)?;
        file.set_len(keep as u64)?;
        file.sync_data()?;
        let mut file = file;
        io::Seek::seek(&mut file, io::SeekFrom::End(0))?;
        Ok((Self::start(path, file)?, existing))
    }

    fn start(path: &Path, file: File) -> io::Result<Self> {
        let (tx, rx) = sync_channel::<Cmd>(IN_FLIGHT);
        let thread = std::thread::Builder::new()
            .name("wmra-jsonl".into())
            .spawn(move || {
                let mut w = BufWriter::with_capacity(1 << 16, file);
                while let Ok(cmd) = rx.recv() {
                    match cmd {
                        Cmd::Write(b) => w.write_all(&b)?,
                        Cmd::Flush => w.flush()?,
                    }
                }
                w.flush()?;
                w.get_ref().sync_data()
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            buf: Vec::with_capacity(CHUNK),
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    fn send(&mut self, cmd: Cmd) -> io::Result<()> {
        let gone = || {
            io::Error::other(format!(
                "the writer thread of {} has stopped (an earlier write failed)",
                self.path.display()
            ))
        };
        match &self.tx {
            Some(tx) => tx.send(cmd).map_err(|_| gone()),
            None => Err(gone()),
        }
    }

    /// Write what is buffered, flush, sync and stop the thread: the first I/O error of the
    /// file, if any. Blocks: call it from a blocking context.
    pub fn finish(mut self) -> io::Result<()> {
        let rest = std::mem::take(&mut self.buf);
        let sent = if rest.is_empty() {
            Ok(())
        } else {
            self.send(Cmd::Write(rest))
        };
        self.tx = None;
        let joined = match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| io::Error::other("the JSONL writer thread panicked"))?,
            None => Ok(()),
        };
        joined.and(sent)
    }
}

impl Write for JsonlFile {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.buf.extend_from_slice(b);
        if self.buf.len() >= CHUNK {
            let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK));
            self.send(Cmd::Write(chunk))?;
        }
        Ok(b.len())
    }

    /// Hand what is buffered to the thread and ask it to flush, without waiting for the disk.
    fn flush(&mut self) -> io::Result<()> {
        if !self.buf.is_empty() {
            let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK));
            self.send(Cmd::Write(chunk))?;
        }
        self.send(Cmd::Flush)
    }
}

impl Drop for JsonlFile {
    fn drop(&mut self) {
        if !self.buf.is_empty() {
            let rest = std::mem::take(&mut self.buf);
            let _ = self.send(Cmd::Write(rest));
        }
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appending_keeps_complete_lines_and_cuts_a_torn_one() {
        let dir = std::env::temp_dir().join(format!("wmra-jsonl-append-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("r.jsonl");
        let line = |k: u64| {
            format!(
                "{{\"step\":{k},\"t\":0.1,\"q\":[0,0,0,0],\"qd\":[0,0,0,0],\"tau\":[1,2,3,4]}}\n"
            )
        };
        let (f, e) = JsonlFile::append(&path, 4).expect("new file");
        assert!(e.is_none());
        f.finish().expect("finish");
        let torn = format!("{}{}{}", line(0), line(1), &line(2)[..20]);
        std::fs::write(&path, &torn).expect("write");
        // A model of another DOF count is refused, and the file left as it is.
        let e = JsonlFile::append(&path, 5).expect_err("5 DOF");
        assert!(
            e.to_string()
                .contains("its lines have 4 entries per joint vector, the model has 5 DOF"),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&path).expect("read"), torn);
        let (mut f, e) = JsonlFile::append(&path, 4).expect("reopen");
        let e = e.expect("lines");
        assert_eq!((e.lines, e.first, e.last.step, e.cut), (2, 0, 1, 20));
        f.write_all(line(2).as_bytes()).expect("write");
        f.finish().expect("finish");
        let text = std::fs::read_to_string(&path).expect("read");
        assert_eq!(text, format!("{}{}{}", line(0), line(1), line(2)));
        // A torn line that has its newline but not its content is cut too; a gap is refused.
        assert_eq!(complete_prefix(b"{\"step\"\n").expect("torn").0, 0);
        let gap = format!("{}{}", line(0), line(2));
        let e = complete_prefix(gap.as_bytes()).expect_err("gap");
        assert!(e.contains("line 2 has step 2, expected 1"), "{e}");
        let five = line(1)
            .replace("\"q\":[0,0,0,0]", "\"q\":[0,0,0,0,0]")
            .replace("\"qd\":[0,0,0,0]", "\"qd\":[0,0,0,0,0]");
        let five = five.replace("[1,2,3,4]", "[1,2,3,4,5]");
        let mixed = format!("{}{}{}", line(0), five, line(2));
        let e = complete_prefix(mixed.as_bytes()).expect_err("mixed DOF");
        assert!(e.contains("line 2 has 5 entries per joint vector"), "{e}");
        let bad = format!("nonsense\n{}", line(0));
        assert!(complete_prefix(bad.as_bytes())
            .expect_err("bad")
            .contains("line 1"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn everything_written_is_in_the_file_after_finish() {
        let dir = std::env::temp_dir().join(format!("wmra-jsonl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("a.jsonl");
        let mut f = JsonlFile::create(&path).expect("create");
        let line = b"{\"step\":0}\n";
        for _ in 0..20_000 {
            f.write_all(line).expect("write");
        }
        f.flush().expect("flush");
        f.write_all(b"last\n").expect("write");
        f.finish().expect("finish");
        let text = std::fs::read_to_string(&path).expect("read");
        assert_eq!(text.len(), 20_000 * line.len() + 5);
        assert!(text.ends_with("last\n"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
