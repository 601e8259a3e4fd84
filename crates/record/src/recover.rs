//! `tpm recover`: a log cut off by SIGKILL, a power loss or a full disk (`NAME.mcap.part`, no
//! summary, no footer, a last chunk half written) rewritten as a valid MCAP file.
//!
//! Every complete chunk is kept (a chunk is complete when its whole record is in the file and
//! its CRC matches); the messages of the last tick are kept only if the tick is whole (as many
//! messages as the tick before it). The metadata is copied, and `run_end` says
//! `status = recovered` with the ticks saved and the time of the last one.

use super::{io_message, mcap_message};
use mcap::McapError;
use mcap::records::{ChunkHeader, MessageHeader, Metadata, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// A record, or a chunk's decompressed records, larger than this is treated as damage.
const MAX_RECORD_BYTES: u64 = 256 << 20;

/// Bytes read at a time: a damaged length asks for up to [`MAX_RECORD_BYTES`], and the buffer
/// grows only as far as the input really goes.
const READ_PIECE: usize = 1 << 16;

/// What [`recover`] saved.
#[derive(Clone, Debug, PartialEq)]
pub struct Recovered {
    /// Ticks (distinct log times of the messages) written.
    pub ticks: u64,
    /// Messages written.
    pub messages: u64,
    /// Complete chunks read.
    pub chunks: u64,
    /// Simulation time of the last tick saved, s (with the log's `start_offset_ns`).
    pub t_end: Option<f64>,
    /// Bytes of the input after the last record that could be read.
    pub lost_bytes: u64,
}

/// Why a log could not be recovered.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecoverError {
    /// The input could not be read.
    #[error("{}: cannot read: {}", path.display(), io_message(source))]
    Read {
        /// The input.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
    /// The input does not start as an MCAP file.
    #[error("{}: not an MCAP log ({reason})", path.display())]
    NotMcap {
        /// The input.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// Writing the output failed.
    #[error("{}: writing the recovered log: {}", path.display(), mcap_message(source))]
    Write {
        /// The output.
        path: PathBuf,
        /// What failed underneath.
        source: mcap::McapError,
    },
    /// Closing or renaming the output failed.
    #[error("{}: closing the recovered log: {}", path.display(), io_message(source))]
    Close {
        /// The output.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
}

/// Messages of one log time, held until the next log time shows the tick is complete.
struct Tick {
    log_time: u64,
    messages: Vec<(MessageHeader, Vec<u8>)>,
}

/// The output side: the new file and what is copied into it.
struct Copy<'a, W: Write + Seek> {
    /// `Some` until the input's header record creates the writer.
    output: Option<W>,
    writer: Option<mcap::Writer<W>>,
    out: &'a Path,
    metadata: Vec<Metadata>,
    start_offset_ns: Option<u64>,
    pending: Option<Tick>,
    last_tick_len: usize,
    done: Recovered,
}

/// What to do after a record.
enum Next {
    Go,
    /// The data section ended (a finished log) or the input is damaged from here.
    Stop,
}

impl<W: Write + Seek> Copy<'_, W> {
    fn error(&self, source: mcap::McapError) -> RecoverError {
        RecoverError::Write {
            path: self.out.to_path_buf(),
            source,
        }
    }

    /// One top-level record of the input, `raw` its bytes after the opcode and length.
    fn record(&mut self, record: Record, raw: &[u8]) -> Result<Next, RecoverError> {
        match record {
            Record::Header(h) if self.writer.is_none() => {
                let Some(output) = self.output.take() else {
                    return Ok(Next::Stop);
                };
                let w = mcap::WriteOptions::new()
                    .profile(h.profile)
                    .compression(Some(mcap::Compression::Zstd))
                    .compression_level(1)
                    .chunk_size(Some(1024 * 1024))
                    .library(format!(
                        "tpm recover {} ({})",
                        env!("CARGO_PKG_VERSION"),
                        mcap::LIBRARY_IDENTIFIER
                    ))
                    .create(output)
                    .map_err(|e| self.error(e))?;
                self.writer = Some(w);
            }
            Record::Metadata(m) => {
                if m.name == "run" {
                    self.start_offset_ns = m
                        .metadata
                        .get("start_offset_ns")
                        .and_then(|v| v.parse().ok());
                }
                if m.name != "run_end" {
                    self.metadata.push(m);
                }
            }
            Record::Chunk { header, data } => {
                if self.writer.is_none() {
                    return Ok(Next::Stop);
                }
                // A chunk whose records do not all decode (a bad CRC, a cut, a size over the
                // limit) is not copied.
                let Ok(records) = chunk_records(raw, &header, &data) else {
                    return Ok(Next::Stop);
                };
                self.done.chunks += 1;
                for r in records {
                    self.inner(r)?;
                }
            }
            Record::Footer(_) | Record::DataEnd(_) => return Ok(Next::Stop),
            r @ (Record::Schema { .. } | Record::Channel(_) | Record::Message { .. }) => {
                if self.writer.is_none() {
                    return Ok(Next::Stop);
                }
                self.inner(r)?;
            }
            _ => {}
        }
        Ok(Next::Go)
    }

    /// A schema, channel or message: schemas and channels at once (with their ids), messages
    /// through the pending tick.
    fn inner(&mut self, record: Record) -> Result<(), RecoverError> {
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
        };
        let added = match record {
            Record::Schema { header, data } => w
                .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                .map(drop),
            Record::Channel(c) => w
                .add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )
                .map(drop),
            Record::Message { header, data } => {
                match &self.pending {
                    Some(tick) if tick.log_time == header.log_time => {}
                    // Time going back is damage: the message is dropped.
                    Some(tick) if tick.log_time > header.log_time => return Ok(()),
                    _ => self.flush()?,
                }
                self.pending
                    .get_or_insert_with(|| Tick {
                        log_time: header.log_time,
                        messages: Vec::new(),
                    })
                    .messages
                    .push((header, data.into_owned()));
                Ok(())
            }
            _ => Ok(()),
        };
        added.map_err(|e| self.error(e))
    }

    /// Writes the pending tick.
    fn flush(&mut self) -> Result<(), RecoverError> {
        let (Some(tick), Some(w)) = (self.pending.take(), self.writer.as_mut()) else {
            return Ok(());
        };
        self.last_tick_len = tick.messages.len();
        for (header, data) in &tick.messages {
            match w.write_to_known_channel(header, data) {
                Ok(()) => self.done.messages += 1,
                // A message on a channel the file never declared is damage: skipped.
                Err(mcap::McapError::UnknownChannel(..)) => {}
                Err(e) => return Err(self.error(e)),
            }
        }
        self.done.ticks += 1;
        self.done.t_end = Some(tick.log_time as f64);
        Ok(())
    }

    /// The last tick if it is whole (as many messages as the one before), the metadata,
    /// `run_end`, the summary and the footer.
    fn finish(mut self, path: &Path) -> Result<(Recovered, W), RecoverError> {
        if self
            .pending
            .as_ref()
            .is_some_and(|t| self.last_tick_len == 0 || t.messages.len() < self.last_tick_len)
        {
            self.pending = None;
        }
        self.flush()?;
        let Some(mut w) = self.writer.take() else {
            return Err(RecoverError::NotMcap {
                path: path.to_path_buf(),
                reason: "no header record at its start".into(),
            });
        };
        let offset = self.start_offset_ns.unwrap_or(0) as f64;
        self.done.t_end = self.done.t_end.map(|ns| (ns - offset) * 1e-9);
        let mut end = BTreeMap::from([
            ("status".to_string(), "recovered".to_string()),
            ("ticks".to_string(), self.done.ticks.to_string()),
        ]);
        if let Some(t) = self.done.t_end {
            end.insert("t_end".into(), format!("{t}"));
        }
        self.metadata.push(Metadata {
            name: "run_end".into(),
            metadata: end,
        });
        for m in &self.metadata {
            w.write_metadata(m).map_err(|e| self.error(e))?;
        }
        w.finish().map_err(|e| self.error(e))?;
        Ok((self.done, w.into_inner()))
    }
}

/// Copies what `input` holds of an MCAP log into a new MCAP file on `output`. Errors name
/// `path` (the input) or `out` (the output).
pub fn recover<R: Read, W: Write + Seek>(
    mut input: R,
    output: W,
    path: &Path,
    out: &Path,
) -> Result<(Recovered, W), RecoverError> {
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_skip_end_magic(true)
        .with_record_length_limit(MAX_RECORD_BYTES as usize);
    let mut reader = LinearReader::new_with_options(options);
    let mut copy = Copy {
        output: Some(output),
        writer: None,
        out,
        metadata: Vec::new(),
        start_offset_ns: None,
        pending: None,
        last_tick_len: 0,
        done: Recovered {
            ticks: 0,
            messages: 0,
            chunks: 0,
            t_end: None,
            lost_bytes: 0,
        },
    };
    let (mut read, mut used) = (0u64, 8u64);
    while let Some(Ok(event)) = reader.next_event() {
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let got =
                    read_some(&mut input, reader.insert(n.min(READ_PIECE))).map_err(|source| {
                        RecoverError::Read {
                            path: path.to_path_buf(),
                            source,
                        }
                    })?;
                reader.notify_read(got);
                read += got as u64;
                if got == 0 {
                    break;
                }
            }
            LinearReadEvent::Record { data, opcode } => {
                let length = data.len() as u64 + 9;
                let Ok(record) = parse_record(opcode, data) else {
                    break;
                };
                used += length;
                if let Next::Stop = copy.record(record, data)? {
                    break;
                }
            }
        }
    }
    copy.done.lost_bytes = read.saturating_sub(used);
    copy.finish(path)
}

/// The records of a chunk (`body`: the chunk record without its opcode and length; `header`
/// and `payload` as parsed from it), none longer than the chunk's uncompressed size (mcap's
/// `ChunkReader` has no such limit: a damaged length inside a compressed chunk made it reserve
/// that many bytes, up to 2^64, and abort) and, uncompressed, each within the chunk.
fn chunk_records(
    body: &[u8],
    header: &ChunkHeader,
    payload: &[u8],
) -> Result<Vec<Record<'static>>, McapError> {
    if header.uncompressed_size > MAX_RECORD_BYTES {
        return Err(McapError::ChunkTooLarge(header.uncompressed_size));
    }
    if header.compression.is_empty() && !records_fit(payload) {
        return Err(McapError::UnexpectedEoc);
    }
    let uncompressed_size = header.uncompressed_size;
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(body.len().max(uncompressed_size as usize));
    let mut reader = LinearReader::new_with_options(options);
    let n = 9 + body.len();
    let buf = reader.insert(n);
    buf[0] = mcap::records::op::CHUNK;
    buf[1..9].copy_from_slice(&(body.len() as u64).to_le_bytes());
    buf[9..n].copy_from_slice(body);
    reader.notify_read(n);
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(_) => reader.notify_read(0),
            LinearReadEvent::Record { data, opcode } => {
                records.push(parse_record(opcode, data)?.into_owned());
            }
        }
    }
    Ok(records)
}

/// `mcap::parse_record`, except that an attachment shorter than its own header is an error:
/// mcap 0.26 slices it out of bounds (a panic).
fn parse_record(opcode: u8, data: &[u8]) -> Result<Record<'_>, McapError> {
    let needed = attachment_size(data);
    if opcode == mcap::records::op::ATTACHMENT && needed > data.len() {
        return Err(McapError::BadAttachmentLength {
            header: needed as u64,
            available: data.len() as u64,
        });
    }
    mcap::parse_record(opcode, data)
}

/// Bytes an attachment record's `body` needs for its header (log_time, create_time, name,
/// media_type, data_len) and the CRC after it.
fn attachment_size(body: &[u8]) -> usize {
    let u32_at = |at: usize| {
        body.get(at..at + 4).map_or(0, |b| {
            u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize
        })
    };
    let name = u32_at(16);
    24 + name + u32_at(20 + name) + 8 + 4
}

/// Checks that the `mcap` crate's readers (`MessageStream`, `read::LinearReader`) can take
/// `bytes` without a panic or an abort: mcap 0.26 slices an attachment shorter than its header
/// out of bounds, reserves whatever length a record inside a compressed chunk claims, and
/// overflows on a record that runs past an uncompressed chunk. The first such record is the
/// error (the readers report every other damage themselves).
pub fn check_damage(bytes: &[u8]) -> Result<(), McapError> {
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_skip_end_magic(true)
        .with_record_length_limit(MAX_RECORD_BYTES as usize);
    let mut reader = LinearReader::new_with_options(options);
    reader.insert(bytes.len()).copy_from_slice(bytes);
    reader.notify_read(bytes.len());
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(_) => reader.notify_read(0),
            LinearReadEvent::Record { data, opcode } => {
                if let Record::Chunk {
                    header,
                    data: inner,
                } = parse_record(opcode, data)?
                {
                    chunk_records(data, &header, &inner)?;
                }
            }
        }
    }
    Ok(())
}

/// Whether each record of an uncompressed chunk's `records` fits in what is left of it (the
/// mcap reader subtracts a record's length from the rest of the chunk unchecked: an overflow,
/// a panic with overflow checks).
fn records_fit(mut records: &[u8]) -> bool {
    while let Some((head, rest)) = records.split_first_chunk::<9>() {
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        match usize::try_from(len) {
            Ok(len) if len <= rest.len() => records = &rest[len..],
            _ => return false,
        }
    }
    records.is_empty()
}

fn read_some<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match input.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            r => return r,
        }
    }
}

/// `tpm recover FILE.part`: recovers into `out` (default: FILE without `.part`), written as
/// `out.recovering` and renamed once closed; the input is only read.
pub fn recover_file(path: &Path, out: &Path) -> Result<Recovered, RecoverError> {
    let read_error = |source| RecoverError::Read {
        path: path.to_path_buf(),
        source,
    };
    let input = std::fs::File::open(path).map_err(read_error)?;
    if let Ok(m) = std::fs::metadata(out)
        && !m.is_file()
    {
        return Err(RecoverError::Close {
            path: out.to_path_buf(),
            source: std::io::Error::other("it exists and is not a regular file"),
        });
    }
    // Not `part_path(out)`: that is the input itself for `NAME.mcap.part` -> `NAME.mcap`.
    let mut tmp = out.as_os_str().to_owned();
    tmp.push(".recovering");
    let tmp = PathBuf::from(tmp);
    if tmp == path {
        return Err(RecoverError::NotMcap {
            path: path.to_path_buf(),
            reason: "its name is the recovery's scratch name".into(),
        });
    }
    let close_error = |source| RecoverError::Close {
        path: tmp.clone(),
        source,
    };
    let file = std::fs::File::create(&tmp).map_err(close_error)?;
    let result = recover(
        std::io::BufReader::with_capacity(1 << 16, input),
        std::io::BufWriter::with_capacity(1 << 16, file),
        path,
        &tmp,
    );
    let (done, writer) = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let file = writer
        .into_inner()
        .map_err(|e| close_error(e.into_error()))?;
    file.sync_all().map_err(close_error)?;
    drop(file);
    std::fs::rename(&tmp, out).map_err(|source| RecoverError::Close {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(done)
}
