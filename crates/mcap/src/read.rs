//! [`Recording`]: an MCAP file read whole and walked record by record, every record's file
//! offset known, so a truncated or corrupt file is reported as `<file>: ... at byte <offset>`;
//! the rcmot channels' schemas are checked against the layouts this binary was built with.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use mcap::records::Record;

use crate::channels::{RAW_ENCODING, RcmotChannel};
use crate::write::META_RECORD;

/// Errors of opening a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path}: not an MCAP file (bad magic at byte 0)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends inside a record or before the footer (recorder killed, copy cut short).
    #[error(
        "{path}: truncated at byte {offset} of {len}: {what} ({messages} complete messages before it)"
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Offset of the record that is cut short (or the end of the file).
        offset: u64,
        /// File length.
        len: u64,
        /// What is missing.
        what: String,
        /// Messages read before the cut.
        messages: u64,
    },
    /// A record does not parse.
    #[error("{path}: corrupt record (opcode {opcode:#04x}) at byte {offset}: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Offset of the record.
        offset: u64,
        /// Its opcode.
        opcode: u8,
        /// What is wrong.
        reason: String,
    },
    /// An rcmot channel's schema is not the one this binary reads.
    #[error(
        "{path}: channel {topic} was recorded with schema {recorded}, but this binary reads {expected}: replay it with the rcmot version that recorded it, or re-record"
    )]
    SchemaMismatch {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// Schema name (and layout) in the file.
        recorded: String,
        /// Schema name (and layout) of this binary.
        expected: String,
    },
    /// An rcmot message's length does not fit its channel's layout.
    #[error("{path}: message at byte {offset} on {topic}: {reason}")]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Offset of the message record.
        offset: u64,
        /// The channel's topic.
        topic: String,
        /// What is wrong.
        reason: String,
    },
}

/// One channel of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Message encoding (`rcmot.raw`, `json`).
    pub message_encoding: String,
    /// Schema name.
    pub schema: String,
    /// The rcmot channel, for `rcmot.raw` channels.
    pub rcmot: Option<RcmotChannel>,
    /// Messages on it.
    pub messages: u64,
}

/// One message: where its data lies in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageRef {
    /// MCAP channel id.
    pub channel: u16,
    /// Per-channel sequence.
    pub sequence: u32,
    /// Log time (publish time), ns.
    pub log_time: u64,
    /// Publish time (sensor capture time), ns.
    pub publish_time: u64,
    /// File offset of the message record.
    pub offset: u64,
    data: Range<usize>,
}

/// A whole recording in memory, indexed.
#[derive(Debug)]
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
    channels: BTreeMap<u16, ChannelInfo>,
    messages: Vec<MessageRef>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    attachments: BTreeMap<String, Range<usize>>,
}

const RECORD_HEAD: usize = 9;

/// Position of `inner` (a subslice of `outer`) inside `outer`.
fn offset_in(outer: &[u8], inner: &[u8]) -> usize {
    inner.as_ptr() as usize - outer.as_ptr() as usize
}

impl Recording {
    /// Reads and checks `path` (see the module docs).
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(path, bytes)
    }

    /// Parses the bytes of a recording; `path` names it in errors.
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self, ReadError> {
        let mut r = Self {
            path: path.to_path_buf(),
            bytes: Vec::new(),
            channels: BTreeMap::new(),
            messages: Vec::new(),
            metadata: BTreeMap::new(),
            attachments: BTreeMap::new(),
        };
        let magic = mcap::MAGIC;
        if bytes.len() < magic.len() || &bytes[..magic.len()] != magic {
            return Err(ReadError::NotMcap {
                path: path.to_path_buf(),
            });
        }
        let mut schemas: BTreeMap<u16, (String, String)> = BTreeMap::new();
        let footer = r.walk(&bytes, magic.len(), bytes.len(), &mut schemas, true)?;
        let Some(end) = footer else {
            return Err(r.truncated(
                &bytes,
                bytes.len(),
                "no footer: the recording was not finished",
            ));
        };
        if bytes.len() < end + magic.len() || &bytes[end..end + magic.len()] != magic {
            return Err(r.truncated(&bytes, end, "the closing magic after the footer is missing"));
        }
        r.check_schemas()?;
        r.check_lengths(&bytes)?;
        r.bytes = bytes;
        Ok(r)
    }

    fn truncated(&self, bytes: &[u8], offset: usize, what: &str) -> ReadError {
        ReadError::Truncated {
            path: self.path.clone(),
            offset: offset as u64,
            len: bytes.len() as u64,
            what: what.into(),
            messages: self.messages.len() as u64,
        }
    }

    /// Walks the records in `bytes[start..end]`; returns the end offset of the footer record
    /// when one was found (top level only).
    fn walk(
        &mut self,
        bytes: &[u8],
        start: usize,
        end: usize,
        schemas: &mut BTreeMap<u16, (String, String)>,
        top: bool,
    ) -> Result<Option<usize>, ReadError> {
        let mut pos = start;
        while pos < end {
            if end - pos < RECORD_HEAD {
                return Err(self.truncated(bytes, pos, "the file ends inside a record header"));
            }
            let opcode = bytes[pos];
            let mut len8 = [0u8; 8];
            len8.copy_from_slice(&bytes[pos + 1..pos + RECORD_HEAD]);
            let len = u64::from_le_bytes(len8);
            let body_start = pos + RECORD_HEAD;
            if len > (end - body_start) as u64 {
                if !top {
                    return Err(self.corrupt(
                        pos,
                        opcode,
                        format!(
                            "record of {len} bytes overruns its chunk ({} bytes left)",
                            end - body_start
                        ),
                    ));
                }
                return Err(self.truncated(
                    bytes,
                    pos,
                    &format!(
                        "record of {len} bytes, {} bytes left in the file",
                        end - body_start
                    ),
                ));
            }
            let body = &bytes[body_start..body_start + len as usize];
            let record = mcap::parse_record(opcode, body)
                .map_err(|e| self.corrupt(pos, opcode, e.to_string()))?;
            let next = body_start + len as usize;
            match record {
                Record::Footer(_) if top => return Ok(Some(next)),
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, (header.name, header.encoding));
                }
                Record::Channel(c) => {
                    let schema = schemas
                        .get(&c.schema_id)
                        .map(|s| s.0.clone())
                        .unwrap_or_default();
                    let rcmot = (c.message_encoding == RAW_ENCODING)
                        .then(|| RcmotChannel::from_topic(&c.topic))
                        .flatten();
                    if c.message_encoding == RAW_ENCODING && rcmot.is_none() {
                        return Err(ReadError::SchemaMismatch {
                            path: self.path.clone(),
                            topic: c.topic.clone(),
                            recorded: schema,
                            expected: "none: this binary knows no such rcmot service".into(),
                        });
                    }
                    self.channels.entry(c.id).or_insert(ChannelInfo {
                        id: c.id,
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        schema,
                        rcmot,
                        messages: 0,
                    });
                }
                Record::Message { header, data } => {
                    let Some(ch) = self.channels.get_mut(&header.channel_id) else {
                        return Err(self.corrupt(
                            pos,
                            opcode,
                            format!(
                                "message on channel {} that no channel record declared",
                                header.channel_id
                            ),
                        ));
                    };
                    ch.messages += 1;
                    let at = offset_in(bytes, &data);
                    self.messages.push(MessageRef {
                        channel: header.channel_id,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        offset: pos as u64,
                        data: at..at + data.len(),
                    });
                }
                Record::Chunk { header, data } => {
                    if !header.compression.is_empty() {
                        return Err(self.corrupt(pos, opcode, format!(
                            "chunk compressed with {:?}: this build reads uncompressed chunks only",
                            header.compression
                        )));
                    }
                    let at = offset_in(bytes, &data);
                    self.walk(bytes, at, at + data.len(), schemas, false)?;
                }
                Record::Metadata(m) => {
                    self.metadata.insert(m.name, m.metadata);
                }
                Record::Attachment { header, data, .. } => {
                    let at = offset_in(bytes, &data);
                    self.attachments.insert(header.name, at..at + data.len());
                }
                _ => {}
            }
            pos = next;
        }
        Ok(None)
    }

    fn corrupt(&self, offset: usize, opcode: u8, reason: String) -> ReadError {
        ReadError::Corrupt {
            path: self.path.clone(),
            offset: offset as u64,
            opcode,
            reason,
        }
    }

    fn check_schemas(&self) -> Result<(), ReadError> {
        for c in self.channels.values() {
            let Some(ch) = c.rcmot else { continue };
            if c.schema != ch.schema_name() {
                return Err(ReadError::SchemaMismatch {
                    path: self.path.clone(),
                    topic: c.topic.clone(),
                    recorded: c.schema.clone(),
                    expected: ch.schema_name().into(),
                });
            }
        }
        Ok(())
    }

    fn check_lengths(&self, bytes: &[u8]) -> Result<(), ReadError> {
        for m in &self.messages {
            let c = &self.channels[&m.channel];
            let Some(ch) = c.rcmot else { continue };
            let l = ch.layout();
            let n = bytes[m.data.clone()].len();
            let ok = match l.element {
                None => n == l.header_bytes,
                Some(_) => {
                    n >= l.header_bytes
                        && (n - l.header_bytes).is_multiple_of(l.element_bytes.max(1))
                }
            };
            if !ok {
                return Err(ReadError::BadMessage {
                    path: self.path.clone(),
                    offset: m.offset,
                    topic: c.topic.clone(),
                    reason: format!(
                        "{n} bytes do not fit {} ({} header bytes{})",
                        l.header,
                        l.header_bytes,
                        l.element
                            .map(|e| format!(" + n × {} bytes of {e}", l.element_bytes))
                            .unwrap_or_default()
                    ),
                });
            }
        }
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The channels by id.
    pub fn channels(&self) -> &BTreeMap<u16, ChannelInfo> {
        &self.channels
    }

    /// The channel id of rcmot channel `ch`, if recorded.
    pub fn channel_id(&self, ch: RcmotChannel) -> Option<u16> {
        self.channels
            .values()
            .find(|c| c.rcmot == Some(ch))
            .map(|c| c.id)
    }

    /// Every message, in file order (the recorder writes in log-time order per channel).
    pub fn messages(&self) -> &[MessageRef] {
        &self.messages
    }

    /// The bytes of message `m`.
    pub fn data(&self, m: &MessageRef) -> &[u8] {
        &self.bytes[m.data.clone()]
    }

    /// The messages of rcmot channel `ch`, in file order.
    pub fn messages_of(&self, ch: RcmotChannel) -> impl Iterator<Item = &MessageRef> {
        let id = self.channel_id(ch);
        self.messages.iter().filter(move |m| Some(m.channel) == id)
    }

    /// The `rcmot.recording` metadata (producer, clock offset, ...).
    pub fn info(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(META_RECORD)
    }

    /// Every metadata record by name.
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.metadata
    }

    /// The attachment `name` (e.g. `radar.cfg`).
    pub fn attachment(&self, name: &str) -> Option<&[u8]> {
        self.attachments.get(name).map(|r| &self.bytes[r.clone()])
    }
}

/// The attachment `name` of the MCAP file at `path`, without reading the file whole: walks the
/// top-level records by their lengths (a seek per record; chunks are skipped, not read) up to
/// the data end, so it costs a few reads even on a multi-gigabyte recording. `Ok(None)` when
/// the file has no such attachment. The file is not otherwise checked ([`Recording::open`]
/// does that).
pub fn read_attachment(path: &Path, name: &str) -> Result<Option<Vec<u8>>, ReadError> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let magic = mcap::MAGIC;
    let mut head = vec![0u8; magic.len()];
    if f.read_exact(&mut head).is_err() || head != magic {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let truncated = |offset: u64, what: &str| ReadError::Truncated {
        path: path.to_path_buf(),
        offset,
        len,
        what: what.into(),
        messages: 0,
    };
    let mut pos = magic.len() as u64;
    while pos < len {
        let mut rh = [0u8; RECORD_HEAD];
        if len - pos < RECORD_HEAD as u64 {
            return Err(truncated(pos, "the file ends inside a record header"));
        }
        f.read_exact(&mut rh).map_err(io)?;
        let opcode = rh[0];
        let body_len = u64::from_le_bytes(rh[1..].try_into().expect("8 bytes"));
        let body_start = pos + RECORD_HEAD as u64;
        if body_len > len - body_start {
            return Err(truncated(
                pos,
                &format!(
                    "record of {body_len} bytes, {} bytes left in the file",
                    len - body_start
                ),
            ));
        }
        match opcode {
            // Data end, footer: no attachment after them.
            0x0F | 0x02 => return Ok(None),
            // Attachment.
            0x09 => {
                let mut body = vec![0u8; body_len as usize];
                f.read_exact(&mut body).map_err(io)?;
                let corrupt = |reason: String| ReadError::Corrupt {
                    path: path.to_path_buf(),
                    offset: pos,
                    opcode,
                    reason,
                };
                match mcap::parse_record(opcode, &body).map_err(|e| corrupt(e.to_string()))? {
                    Record::Attachment { header, data, .. } if header.name == name => {
                        return Ok(Some(data.into_owned()));
                    }
                    _ => {}
                }
            }
            _ => {
                f.seek(SeekFrom::Start(body_start + body_len)).map_err(io)?;
            }
        }
        pos = body_start + body_len;
    }
    Err(truncated(
        len,
        "no data end: the recording was not finished",
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::value_bytes;
    use crate::write::RecordingWriter;
    use shm_types::Tracks;

    fn sample(dir: &Path) -> (PathBuf, Vec<u8>) {
        let path = dir.join("r.mcap");
        let mut w = RecordingWriter::create(&path, "test", 5, &BTreeMap::new()).unwrap();
        let mut t = Tracks::EMPTY;
        for i in 0..20u64 {
            t.frame.seq = i;
            w.write_rcmot(RcmotChannel::TracksFusion, 100 + i, 50 + i, value_bytes(&t))
                .unwrap();
        }
        w.attach("radar.cfg", "text/plain", 1, b"profileCfg 0")
            .unwrap();
        assert_eq!(w.finish().unwrap(), 20);
        let bytes = std::fs::read(&path).unwrap();
        (path, bytes)
    }

    #[test]
    fn reads_back_what_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = sample(dir.path());
        let r = Recording::open(&path).unwrap();
        let msgs: Vec<_> = r.messages_of(RcmotChannel::TracksFusion).collect();
        assert_eq!(msgs.len(), 20);
        assert_eq!(msgs[3].log_time, 103);
        assert_eq!(msgs[3].publish_time, 53);
        let t: Tracks = crate::channels::read_value(r.data(msgs[3])).unwrap();
        assert_eq!(t.frame.seq, 3);
        assert_eq!(r.info().unwrap()["clock_offset_ns"], "5");
        assert_eq!(r.attachment("radar.cfg"), Some(&b"profileCfg 0"[..]));
    }

    #[test]
    fn one_attachment_is_read_without_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let (path, bytes) = sample(dir.path());
        assert_eq!(
            read_attachment(&path, "radar.cfg").unwrap().as_deref(),
            Some(&b"profileCfg 0"[..])
        );
        assert_eq!(read_attachment(&path, "meta.json").unwrap(), None);
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_attachment(&cut, "meta.json").unwrap_err().to_string();
        assert!(e.contains("cut.mcap") && e.contains("truncated"), "{e}");
        std::fs::write(&cut, b"not an mcap").unwrap();
        let e = read_attachment(&cut, "meta.json").unwrap_err().to_string();
        assert!(e.contains("not an MCAP file"), "{e}");
    }

    #[test]
    fn truncation_names_file_and_offset() {
        let dir = tempfile::tempdir().unwrap();
        let (path, bytes) = sample(dir.path());
        for cut in [bytes.len() - 3, bytes.len() / 2, 20] {
            let e = Recording::from_bytes(&path, bytes[..cut].to_vec()).unwrap_err();
            let msg = e.to_string();
            assert!(matches!(e, ReadError::Truncated { .. }), "{msg}");
            assert!(
                msg.contains("r.mcap") && msg.contains("truncated at byte"),
                "{msg}"
            );
        }
        let e = Recording::from_bytes(&path, b"hello world".to_vec()).unwrap_err();
        assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
    }

    #[test]
    fn corruption_names_the_record_offset() {
        let dir = tempfile::tempdir().unwrap();
        let (path, mut bytes) = sample(dir.path());
        // The first record after the magic is the header: give it an absurd length.
        bytes[9..17].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = Recording::from_bytes(&path, bytes).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("at byte 8"), "{msg}");
        // A schema record whose string length overruns its body.
        let (_, mut bytes) = sample(dir.path());
        let at = bytes
            .windows(15)
            .position(|w| w == b"rcmot.Tracks.v1")
            .unwrap();
        bytes[at - 4..at].copy_from_slice(&1000u32.to_le_bytes());
        let e = Recording::from_bytes(&path, bytes).unwrap_err();
        assert!(matches!(e, ReadError::Corrupt { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("corrupt record (opcode 0x03) at byte"),
            "{e}"
        );
    }

    #[test]
    fn other_schema_versions_are_refused_naming_both() {
        let dir = tempfile::tempdir().unwrap();
        let (path, mut bytes) = sample(dir.path());
        // Same length, other version: what a binary with a bumped layout would have written.
        for w in 0..bytes.len() - 15 {
            if &bytes[w..w + 15] == b"rcmot.Tracks.v1" {
                bytes[w + 14] = b'9';
            }
        }
        let e = Recording::from_bytes(&path, bytes).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, ReadError::SchemaMismatch { .. }), "{msg}");
        assert!(
            msg.contains("rcmot.Tracks.v9") && msg.contains("rcmot.Tracks.v1"),
            "{msg}"
        );
    }
}
