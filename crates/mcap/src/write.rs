//! [`RecordingWriter`]: one MCAP file with rcmot channels (exact bytes) and Foxglove JSON
//! channels (for viewers), plus metadata and attachments.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::channels::{LAYOUT_ENCODING, RAW_ENCODING, RcmotChannel};
use crate::foxglove::JsonSchema;

/// Profile written into the MCAP header.
pub const PROFILE: &str = "rcmot";
/// Name of the metadata record describing the recording ([`RecordingWriter::create`]).
pub const META_RECORD: &str = "rcmot.recording";
/// Chunk size: small enough that a reader seeks in steps of a few frames.
const CHUNK_BYTES: u64 = 4 * 1024 * 1024;

/// Errors of writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file could not be created.
    #[error("{path}: cannot create: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The MCAP writer failed (disk full, I/O error).
    #[error("{path}: writing MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
}

/// An MCAP file being written. Channels are registered on first use; [`finish`](Self::finish)
/// writes the summary (indexes, statistics). A file not finished (process killed) has no
/// footer: the reader reports it as truncated at the offset where it ends.
pub struct RecordingWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    rcmot: BTreeMap<RcmotChannel, u16>,
    json: BTreeMap<String, u16>,
    sequences: BTreeMap<u16, u32>,
    bytes_written: u64,
    messages: u64,
}

impl std::fmt::Debug for RecordingWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

impl RecordingWriter {
    /// Creates `path` (truncating) and writes the header and the `rcmot.recording` metadata
    /// (`producer`, the monotonic→wall `clock_offset_ns`, plus `extra`).
    pub fn create(
        path: &Path,
        producer: &str,
        clock_offset_ns: i64,
        extra: &BTreeMap<String, String>,
    ) -> Result<Self, WriteError> {
        let file = File::create(path).map_err(|source| WriteError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("rcmot-mcap {}", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .chunk_size(Some(CHUNK_BYTES))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| WriteError::Mcap {
                path: path.to_path_buf(),
                source,
            })?;
        let mut w = Self {
            path: path.to_path_buf(),
            writer,
            rcmot: BTreeMap::new(),
            json: BTreeMap::new(),
            sequences: BTreeMap::new(),
            bytes_written: 0,
            messages: 0,
        };
        let mut meta = extra.clone();
        meta.insert("producer".into(), producer.into());
        meta.insert("clock_offset_ns".into(), clock_offset_ns.to_string());
        meta.insert("format".into(), "rcmot.recording.v1".into());
        let m = mcap::records::Metadata {
            name: META_RECORD.into(),
            metadata: meta,
        };
        w.writer
            .write_metadata(&m)
            .map_err(|source| w.err(source))?;
        Ok(w)
    }

    fn err(&self, source: mcap::McapError) -> WriteError {
        WriteError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Message payload bytes written so far (all channels).
    pub fn bytes_written(&self) -> u64 {
        self.bytes_written
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    fn rcmot_channel(&mut self, ch: RcmotChannel) -> Result<u16, WriteError> {
        if let Some(id) = self.rcmot.get(&ch) {
            return Ok(*id);
        }
        let schema = self
            .writer
            .add_schema(
                ch.schema_name(),
                LAYOUT_ENCODING,
                ch.schema_data().as_bytes(),
            )
            .map_err(|e| self.err(e))?;
        let l = ch.layout();
        let mut md = BTreeMap::new();
        md.insert("service".to_string(), ch.service().to_string());
        md.insert("header".to_string(), l.header.to_string());
        md.insert("header_bytes".to_string(), l.header_bytes.to_string());
        if let Some(e) = l.element {
            md.insert("element".to_string(), e.to_string());
            md.insert("element_bytes".to_string(), l.element_bytes.to_string());
        }
        let id = self
            .writer
            .add_channel(schema, &ch.topic(), RAW_ENCODING, &md)
            .map_err(|e| self.err(e))?;
        self.rcmot.insert(ch, id);
        Ok(id)
    }

    fn json_channel(&mut self, topic: &str, schema: JsonSchema) -> Result<u16, WriteError> {
        if let Some(id) = self.json.get(topic) {
            return Ok(*id);
        }
        let sid = self
            .writer
            .add_schema(schema.name, "jsonschema", schema.schema.as_bytes())
            .map_err(|e| self.err(e))?;
        let id = self
            .writer
            .add_channel(sid, topic, "json", &BTreeMap::new())
            .map_err(|e| self.err(e))?;
        self.json.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write(
        &mut self,
        id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let seq = self.sequences.entry(id).or_insert(0);
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: *seq,
            log_time,
            publish_time,
        };
        *seq = seq.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.err(e))?;
        self.bytes_written += data.len() as u64;
        self.messages += 1;
        Ok(())
    }

    /// Writes one rcmot message: `parts` concatenated are the header bytes then the payload
    /// bytes (see [`crate::channels`]). `log_time`: when it was published; `publish_time`: the
    /// capture time of its sensor frame (both ns).
    pub fn write_rcmot(
        &mut self,
        ch: RcmotChannel,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let id = self.rcmot_channel(ch)?;
        self.write(id, log_time, publish_time, data)
    }

    /// Writes one JSON message on the Foxglove channel `topic` with `schema`.
    pub fn write_json(
        &mut self,
        topic: &str,
        schema: JsonSchema,
        log_time: u64,
        publish_time: u64,
        json: &[u8],
    ) -> Result<(), WriteError> {
        let id = self.json_channel(topic, schema)?;
        self.write(id, log_time, publish_time, json)
    }

    /// Stores a file (e.g. `radar.cfg`, `meta.json`) as an attachment.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let a = mcap::Attachment {
            log_time,
            create_time: log_time,
            name: name.into(),
            media_type: media_type.into(),
            data: std::borrow::Cow::Borrowed(data),
        };
        self.writer.attach(&a).map_err(|e| self.err(e))
    }

    /// Writes a metadata record `name`.
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        let m = mcap::records::Metadata {
            name: name.into(),
            metadata,
        };
        self.writer.write_metadata(&m).map_err(|e| self.err(e))
    }

    /// Writes the summary section and the footer, and flushes the file.
    pub fn finish(mut self) -> Result<u64, WriteError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        let mut inner = self.writer.into_inner();
        use std::io::Write;
        inner.flush().map_err(|source| WriteError::Mcap {
            path: self.path.clone(),
            source: mcap::McapError::Io(source),
        })?;
        Ok(self.messages)
    }
}
