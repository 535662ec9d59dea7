//! The JSONL file, written on a thread of its own: the receive loop hands it chunks of lines
//! ([`JsonlFile`] is an `io::Write` that buffers and sends), so neither a slow disk nor an
//! `fsync`-like flush ever runs on the async runtime. [`JsonlFile::finish`] (from a blocking
//! context) writes the rest, flushes and reports the first I/O error of the whole file.

use std::fs::File;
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

impl JsonlFile {
    /// Create (truncate) `path` and start its writer thread.
    pub fn create(path: &Path) -> io::Result<Self> {
        let file = File::create(path)?;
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
