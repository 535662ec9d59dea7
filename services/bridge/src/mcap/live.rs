//! [`McapFile`]: the MCAP output of a live run, written by a thread of its own.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

use wmra_model::chain::Chain;

use super::{McapError, Opened};
use crate::recorder::Line;

/// Lines handed to the writer thread at once.
const BATCH: usize = 256;
/// Batches in flight before [`McapFile::line`] waits for the writer.
const IN_FLIGHT: usize = 64;

/// An MCAP file written by a thread of its own (the bridge's live output): [`McapFile::line`]
/// only buffers, the thread encodes, compresses and writes.
#[derive(Debug)]
pub struct McapFile {
    path: PathBuf,
    batch: Vec<Line>,
    tx: Option<SyncSender<Vec<Line>>>,
    thread: Option<JoinHandle<Result<(), McapError>>>,
    opened: Opened,
}

impl McapFile {
    /// Create (truncate) `path`, write the start of the file ([`McapRecord::new`]) and start
    /// the writer thread.
    pub fn create(path: &Path, chain: &Chain) -> Result<Self, McapError> {
        let mut rec = super::create(path, chain)?;
        let opened = rec.opened().clone();
        let (tx, rx) = sync_channel::<Vec<Line>>(IN_FLIGHT);
        let p = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("wmra-mcap".into())
            .spawn(move || {
                while let Ok(batch) = rx.recv() {
                    for l in &batch {
                        rec.line(l)?;
                    }
                }
                let out = rec.finish()?;
                out.get_ref().sync_data().map_err(|source| McapError::Io {
                    what: "syncing",
                    path: p,
                    source,
                })
            })
            .map_err(|source| McapError::Io {
                what: "starting the writer thread of",
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Self {
            path: path.to_path_buf(),
            batch: Vec::with_capacity(BATCH),
            tx: Some(tx),
            thread: Some(thread),
            opened,
        })
    }

    /// What the start of the file holds.
    pub fn opened(&self) -> &Opened {
        &self.opened
    }

    /// Queue one line (lines in step order).
    pub fn line(&mut self, l: &Line) -> Result<(), McapError> {
        self.batch.push(*l);
        if self.batch.len() >= BATCH {
            self.send()?;
        }
        Ok(())
    }

    /// Hand the batch to the thread; when the thread has stopped, its error.
    fn send(&mut self) -> Result<(), McapError> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        if let Some(tx) = &self.tx {
            if tx.send(batch).is_ok() {
                return Ok(());
            }
        }
        self.tx = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => Err(e),
            _ => Err(McapError::Stopped(self.path.clone())),
        }
    }

    /// Write what is queued, the summary and the footer, sync and stop the thread: the first
    /// error of the file, if any. Blocks: call it from a blocking context.
    pub fn finish(mut self) -> Result<(), McapError> {
        let sent = if self.batch.is_empty() {
            Ok(())
        } else {
            self.send()
        };
        self.tx = None;
        let joined = match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| McapError::Stopped(self.path.clone()))?,
            None => Ok(()),
        };
        joined.and(sent)
    }
}

impl Drop for McapFile {
    fn drop(&mut self) {
        if !self.batch.is_empty() {
            let _ = self.send();
        }
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
