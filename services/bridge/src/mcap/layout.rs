//! The MCAP layout (<https://mcap.dev/spec>) of this module's files, written record by record:
//! a line's messages go straight into the open chunk's buffer (one copy each, no per-field
//! writes), and a chunk costs one LZ4 pass over its records, one CRC32 over them and one over
//! its compressed bytes. The records' fields are serialized by the `mcap` crate's own record
//! types; only the message record, the hot one, is laid out here.
//!
//! A file: magic, header, schemas and channels (in the data section, each once), then
//! attachments, metadata and chunks in the order written; every chunk is followed by its
//! message indexes (one per channel it holds) and written out and flushed when it closes. The
//! end: data end (with the CRC32 of everything before it), the summary (schemas, channels,
//! statistics, chunk indexes, attachment and metadata indexes, each group once, with its
//! summary offset), the footer (with the summary's CRC32) and the magic.
//!
//! Chunks are LZ4 frames without block or content checksums: the chunk header holds the CRC32
//! of the uncompressed records, which every MCAP reader checks, so LZ4's own XXH32 of the same
//! bytes would only repeat it.

use std::collections::BTreeMap;
use std::io::{self, Cursor, Write};

use binrw::BinWrite;
use mcap::records::{self, op};

/// The chunk's compression, as the chunk header and index name it.
const COMPRESSION: &str = "lz4";
/// A message record's opcode, length and header (channel, sequence, log and publish time).
const MESSAGE_HEAD: usize = 1 + 8 + 2 + 4 + 8 + 8;

fn binrw_io(e: binrw::Error) -> io::Error {
    match e {
        binrw::Error::Io(e) => e,
        e => io::Error::other(e),
    }
}

/// An MCAP file being written to `out`.
pub(super) struct Layout<W: Write> {
    out: W,
    /// Bytes written to `out`.
    pos: u64,
    /// CRC32 of the data section so far.
    data_crc: crc32fast::Hasher,
    scratch: Vec<u8>,
    schemas: Vec<(records::SchemaHeader, Vec<u8>)>,
    channels: Vec<records::Channel>,
    chunk: OpenChunk,
    compressed: Vec<u8>,
    chunk_indexes: Vec<records::ChunkIndex>,
    attachment_indexes: Vec<records::AttachmentIndex>,
    metadata_indexes: Vec<records::MetadataIndex>,
    message_counts: BTreeMap<u16, u64>,
    /// First and last log time of the file's messages.
    bounds: Option<(u64, u64)>,
}

/// The records of the chunk being filled, uncompressed, and their index.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    bounds: Option<(u64, u64)>,
    /// Per channel (in channel order), the log time and offset in `records` of its messages.
    index: BTreeMap<u16, Vec<records::MessageIndexEntry>>,
}

fn widen(bounds: Option<(u64, u64)>, t: u64) -> Option<(u64, u64)> {
    Some(match bounds {
        None => (t, t),
        Some((a, b)) => (a.min(t), b.max(t)),
    })
}

impl<W: Write> Layout<W> {
    /// Start the file: the magic and the header record.
    pub(super) fn new(out: W, library: &str) -> io::Result<Self> {
        let mut l = Self {
            out,
            pos: 0,
            data_crc: crc32fast::Hasher::new(),
            scratch: Vec::with_capacity(4096),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk: OpenChunk::default(),
            compressed: Vec::new(),
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            message_counts: BTreeMap::new(),
            bounds: None,
        };
        l.put(mcap::MAGIC)?;
        l.record(
            op::HEADER,
            &records::Header {
                profile: String::new(),
                library: library.to_string(),
            },
        )?;
        Ok(l)
    }

    /// Write `bytes` to the data section.
    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Write one record, `opcode` and `body`, to the data section.
    fn record<T>(&mut self, opcode: u8, body: &T) -> io::Result<()>
    where
        T: for<'a> BinWrite<Args<'a> = ()>,
    {
        let mut buf = std::mem::take(&mut self.scratch);
        let r = serialize(&mut buf, opcode, body).and_then(|()| self.put(&buf));
        self.scratch = buf;
        r
    }

    /// Add a schema: its id (1, 2, ... in the order added).
    pub(super) fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = self.schemas.len() as u16 + 1;
        let header = records::SchemaHeader {
            id,
            name: name.to_string(),
            encoding: encoding.to_string(),
        };
        let mut buf = std::mem::take(&mut self.scratch);
        let r = serialize_schema(&mut buf, &header, data).and_then(|()| self.put(&buf));
        self.scratch = buf;
        r?;
        self.schemas.push((header, data.to_vec()));
        Ok(id)
    }

    /// Add a channel of `schema_id`, no metadata: its id (1, 2, ... in the order added).
    pub(super) fn channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
    ) -> io::Result<u16> {
        let c = records::Channel {
            id: self.channels.len() as u16 + 1,
            schema_id,
            topic: topic.to_string(),
            message_encoding: message_encoding.to_string(),
            metadata: BTreeMap::new(),
        };
        self.record(op::CHANNEL, &c)?;
        let id = c.id;
        self.channels.push(c);
        Ok(id)
    }

    /// Write an attachment (closes the open chunk first).
    pub(super) fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> io::Result<()> {
        self.close_chunk()?;
        let header = records::AttachmentHeader {
            log_time: 0,
            create_time: 0,
            name: name.to_string(),
            media_type: media_type.to_string(),
        };
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let r = header
            .write_le(&mut Cursor::new(&mut buf))
            .map_err(binrw_io);
        if r.is_ok() {
            buf.extend_from_slice(&(data.len() as u64).to_le_bytes());
            buf.extend_from_slice(data);
            let crc = crc32fast::hash(&buf);
            buf.extend_from_slice(&crc.to_le_bytes());
        }
        let offset = self.pos;
        let r = r.and_then(|()| {
            let mut head = [0u8; 9];
            head[0] = op::ATTACHMENT;
            head[1..].copy_from_slice(&(buf.len() as u64).to_le_bytes());
            self.put(&head)?;
            self.put(&buf)
        });
        self.scratch = buf;
        r?;
        self.attachment_indexes.push(records::AttachmentIndex {
            offset,
            length: self.pos - offset,
            log_time: header.log_time,
            create_time: header.create_time,
            data_size: data.len() as u64,
            name: header.name,
            media_type: header.media_type,
        });
        Ok(())
    }

    /// Write a metadata record (closes the open chunk first).
    pub(super) fn metadata(&mut self, m: &records::Metadata) -> io::Result<()> {
        self.close_chunk()?;
        let offset = self.pos;
        self.record(op::METADATA, m)?;
        self.metadata_indexes.push(records::MetadataIndex {
            offset,
            length: self.pos - offset,
            name: m.name.clone(),
        });
        Ok(())
    }

    /// Append a message to the open chunk: `encode` appends its data to the buffer it is given
    /// (and leaves what was there before alone).
    pub(super) fn message<E>(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        encode: impl FnOnce(&mut Vec<u8>) -> Result<(), E>,
    ) -> Result<(), E> {
        let buf = &mut self.chunk.records;
        let start = buf.len();
        buf.resize(start + MESSAGE_HEAD, 0);
        if let Err(e) = encode(buf) {
            buf.truncate(start);
            return Err(e);
        }
        let len = (buf.len() - start - 9) as u64;
        let head = &mut buf[start..start + MESSAGE_HEAD];
        head[0] = op::MESSAGE;
        head[1..9].copy_from_slice(&len.to_le_bytes());
        head[9..11].copy_from_slice(&channel_id.to_le_bytes());
        head[11..15].copy_from_slice(&sequence.to_le_bytes());
        head[15..23].copy_from_slice(&log_time.to_le_bytes());
        head[23..31].copy_from_slice(&log_time.to_le_bytes());
        self.chunk
            .index
            .entry(channel_id)
            .or_default()
            .push(records::MessageIndexEntry {
                log_time,
                offset: start as u64,
            });
        self.chunk.bounds = widen(self.chunk.bounds, log_time);
        self.bounds = widen(self.bounds, log_time);
        *self.message_counts.entry(channel_id).or_insert(0) += 1;
        Ok(())
    }

    /// Uncompressed bytes in the open chunk.
    pub(super) fn chunk_len(&self) -> usize {
        self.chunk.records.len()
    }

    /// Close the open chunk, if it holds anything: compress it, write it and its message
    /// indexes, and flush `out`.
    pub(super) fn close_chunk(&mut self) -> io::Result<()> {
        if self.chunk.records.is_empty() {
            return Ok(());
        }
        let mut compressed = std::mem::take(&mut self.compressed);
        compressed.clear();
        let mut enc = lz4::EncoderBuilder::new()
            .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
            .checksum(lz4::liblz4::ContentChecksum::NoChecksum)
            .build(compressed)?;
        enc.write_all(&self.chunk.records)?;
        let (compressed, done) = enc.finish();
        self.compressed = compressed;
        done?;

        let (start, end) = self.chunk.bounds.unwrap_or((0, 0));
        let header = records::ChunkHeader {
            message_start_time: start,
            message_end_time: end,
            uncompressed_size: self.chunk.records.len() as u64,
            uncompressed_crc: crc32fast::hash(&self.chunk.records),
            compression: COMPRESSION.to_string(),
            compressed_size: self.compressed.len() as u64,
        };
        let chunk_start = self.pos;
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let r = header
            .write_le(&mut Cursor::new(&mut buf))
            .map_err(binrw_io)
            .and_then(|()| {
                let mut head = [0u8; 9];
                head[0] = op::CHUNK;
                let len = (buf.len() + self.compressed.len()) as u64;
                head[1..].copy_from_slice(&len.to_le_bytes());
                self.put(&head)?;
                self.put(&buf)?;
                let compressed = std::mem::take(&mut self.compressed);
                let r = self.put(&compressed);
                self.compressed = compressed;
                r
            });
        self.scratch = buf;
        r?;
        let chunk_length = self.pos - chunk_start;

        let indexes_start = self.pos;
        let mut offsets = BTreeMap::new();
        for (channel_id, entries) in std::mem::take(&mut self.chunk.index) {
            offsets.insert(channel_id, self.pos);
            self.record(
                op::MESSAGE_INDEX,
                &records::MessageIndex {
                    channel_id,
                    records: entries,
                },
            )?;
        }
        self.chunk_indexes.push(records::ChunkIndex {
            message_start_time: start,
            message_end_time: end,
            chunk_start_offset: chunk_start,
            chunk_length,
            message_index_offsets: offsets,
            message_index_length: self.pos - indexes_start,
            compression: COMPRESSION.to_string(),
            compressed_size: header.compressed_size,
            uncompressed_size: header.uncompressed_size,
        });
        self.chunk.records.clear();
        self.chunk.bounds = None;
        self.out.flush()
    }

    /// Flush `out` (after closing the open chunk).
    pub(super) fn flush(&mut self) -> io::Result<()> {
        self.close_chunk()?;
        self.out.flush()
    }

    /// Close the open chunk and write the data end, the summary, the footer and the magic;
    /// flushed.
    pub(super) fn finish(mut self) -> io::Result<W> {
        self.close_chunk()?;
        let crc = self.data_crc.clone().finalize();
        self.record(
            op::DATA_END,
            &records::DataEnd {
                data_section_crc: crc,
            },
        )?;

        let summary_start = self.pos;
        let mut s = Vec::new();
        let mut offsets = Vec::new();
        let mut group = |s: &mut Vec<u8>, opcode: u8, start: usize| {
            if s.len() > start {
                offsets.push(records::SummaryOffset {
                    group_opcode: opcode,
                    group_start: summary_start + start as u64,
                    group_length: (s.len() - start) as u64,
                });
            }
        };
        let mut at = s.len();
        for (header, data) in &self.schemas {
            append_schema(&mut s, header, data)?;
        }
        group(&mut s, op::SCHEMA, at);
        at = s.len();
        for c in &self.channels {
            append(&mut s, op::CHANNEL, c)?;
        }
        group(&mut s, op::CHANNEL, at);
        at = s.len();
        let (message_start_time, message_end_time) = self.bounds.unwrap_or((0, 0));
        let stats = records::Statistics {
            message_count: self.message_counts.values().sum(),
            schema_count: self.schemas.len() as u16,
            channel_count: self.channels.len() as u32,
            attachment_count: self.attachment_indexes.len() as u32,
            metadata_count: self.metadata_indexes.len() as u32,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time,
            message_end_time,
            channel_message_counts: std::mem::take(&mut self.message_counts),
        };
        append(&mut s, op::STATISTICS, &stats)?;
        group(&mut s, op::STATISTICS, at);
        at = s.len();
        for i in &self.chunk_indexes {
            append(&mut s, op::CHUNK_INDEX, i)?;
        }
        group(&mut s, op::CHUNK_INDEX, at);
        at = s.len();
        for i in &self.attachment_indexes {
            append(&mut s, op::ATTACHMENT_INDEX, i)?;
        }
        group(&mut s, op::ATTACHMENT_INDEX, at);
        at = s.len();
        for i in &self.metadata_indexes {
            append(&mut s, op::METADATA_INDEX, i)?;
        }
        group(&mut s, op::METADATA_INDEX, at);
        let summary_offset_start = summary_start + s.len() as u64;
        for o in &offsets {
            append(&mut s, op::SUMMARY_OFFSET, o)?;
        }
        // The footer; its CRC covers the summary and the footer up to the CRC itself.
        s.push(op::FOOTER);
        s.extend_from_slice(&20u64.to_le_bytes());
        s.extend_from_slice(&summary_start.to_le_bytes());
        s.extend_from_slice(&summary_offset_start.to_le_bytes());
        let crc = crc32fast::hash(&s);
        s.extend_from_slice(&crc.to_le_bytes());
        s.extend_from_slice(mcap::MAGIC);
        self.out.write_all(&s)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Replace `buf` with the record `opcode`, `body`.
fn serialize<T>(buf: &mut Vec<u8>, opcode: u8, body: &T) -> io::Result<()>
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    buf.clear();
    append(buf, opcode, body)
}

/// Append the record `opcode`, `body` to `buf`.
fn append<T>(buf: &mut Vec<u8>, opcode: u8, body: &T) -> io::Result<()>
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    let at = buf.len();
    buf.resize(at + 9, 0);
    let mut c = Cursor::new(&mut *buf);
    c.set_position((at + 9) as u64);
    body.write_le(&mut c).map_err(binrw_io)?;
    let len = (buf.len() - at - 9) as u64;
    buf[at] = opcode;
    buf[at + 1..at + 9].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

/// Replace `buf` with the schema record of `header` and `data`.
fn serialize_schema(
    buf: &mut Vec<u8>,
    header: &records::SchemaHeader,
    data: &[u8],
) -> io::Result<()> {
    buf.clear();
    append_schema(buf, header, data)
}

/// Append the schema record of `header` and `data` (its length-prefixed bytes) to `buf`.
fn append_schema(buf: &mut Vec<u8>, header: &records::SchemaHeader, data: &[u8]) -> io::Result<()> {
    let at = buf.len();
    append(buf, op::SCHEMA, header)?;
    buf.extend_from_slice(&(data.len() as u32).to_le_bytes());
    buf.extend_from_slice(data);
    let len = (buf.len() - at - 9) as u64;
    buf[at + 1..at + 9].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

    /// A small file: two chunks of messages on two channels, an attachment and metadata.
    fn file() -> Vec<u8> {
        let mut l = Layout::new(Vec::new(), "test").expect("header");
        let s = l.schema("s", "protobuf", b"descriptor").expect("schema");
        let a = l.channel(s, "/a", "protobuf").expect("channel a");
        let b = l.channel(0, "/b", "json").expect("channel b");
        for k in 0..10u32 {
            let ch = if k % 3 == 0 { b } else { a };
            l.message(ch, k + 1, 1000 + u64::from(k), |buf| {
                buf.extend_from_slice(&k.to_le_bytes());
                Ok::<(), ()>(())
            })
            .expect("message");
            if k == 4 {
                l.close_chunk().expect("chunk");
            }
        }
        l.attach("a.txt", "text/plain", b"attached")
            .expect("attach");
        l.metadata(&records::Metadata {
            name: "m".into(),
            metadata: BTreeMap::from([("k".into(), "v".into())]),
        })
        .expect("metadata");
        l.message(a, 11, 2000, |buf| {
            buf.push(7);
            Ok::<(), ()>(())
        })
        .expect("message");
        l.finish().expect("finish")
    }

    #[test]
    fn a_strict_reader_checks_every_crc_and_index_of_the_file() {
        let bytes = file();
        let opts = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true);
        let mut r = LinearReader::new_with_options(opts);
        let mut input = &bytes[..];
        let mut ops = Vec::new();
        while let Some(e) = r.next_event() {
            match e.expect("a valid record") {
                LinearReadEvent::ReadRequest(n) => {
                    let n = n.min(input.len());
                    r.insert(n).copy_from_slice(&input[..n]);
                    r.notify_read(n);
                    input = &input[n..];
                }
                LinearReadEvent::Record { opcode, data } => {
                    mcap::parse_record(opcode, data).expect("a parsable record");
                    ops.push(opcode);
                }
            }
        }
        assert_eq!(ops.iter().filter(|&&o| o == op::MESSAGE).count(), 11);
        assert_eq!(ops.last(), Some(&op::FOOTER));

        let summary = mcap::Summary::read(&bytes)
            .expect("summary")
            .expect("a summary");
        let stats = summary.stats.clone().expect("statistics");
        assert_eq!(stats.message_count, 11);
        assert_eq!(
            stats.channel_message_counts,
            BTreeMap::from([(1, 7), (2, 4)])
        );
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (1000, 2000)
        );
        assert_eq!((stats.chunk_count, stats.attachment_count), (3, 1));
        assert_eq!(summary.chunk_indexes.len(), 3);
        let mut seen = 0;
        for ci in &summary.chunk_indexes {
            for (channel, entries) in summary.read_message_indexes(&bytes, ci).expect("indexes") {
                for e in entries {
                    let m = summary
                        .seek_message(&bytes, ci, &e)
                        .expect("indexed message");
                    assert_eq!((m.channel.id, m.log_time), (channel.id, e.log_time));
                    seen += 1;
                }
            }
        }
        assert_eq!(seen, 11);
        let att =
            mcap::read::attachment(&bytes, &summary.attachment_indexes[0]).expect("attachment");
        assert_eq!(&att.data[..], b"attached");
        let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).expect("metadata");
        assert_eq!(meta.metadata["k"], "v");
        let got: Vec<(u16, u64)> = mcap::MessageStream::new(&bytes)
            .expect("stream")
            .map(|m| {
                let m = m.expect("message");
                (m.channel.id, m.log_time)
            })
            .collect();
        assert_eq!(got.len(), 11);
        assert_eq!(got[10], (1, 2000));
    }
}
