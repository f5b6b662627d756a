//! The wire format of rcmot messages between hosts (docs/fleet.md, "Wire format").
//!
//! One Zenoh sample carries one rcmot message: a fixed 48-byte envelope, the message's
//! versioned type name (`rcmot.Tracks.v1`, the same name iceoryx2 compares at service open),
//! then the message's own fixed-layout (`#[repr(C)]`, little-endian) bytes, cut after the last
//! valid list entry (a track list with 5 of its 64 tracks sends 120 + 5·40 bytes, not 2680).
//!
//! ```text
//! offset size field
//!  0     4    magic  b"RCMW"
//!  4     2    wire version (u16 LE) = WIRE_VERSION
//!  6     1    type-name length n (1..=MAX_TYPE_NAME)
//!  7     1    flags (0)
//!  8     4    payload length (u32 LE)
//! 12     4    reserved (0)
//! 16     8    seq: per (rig, channel), +1 per sample the bridge published (u64 LE)
//! 24     8    t_sent_ns: the sender's wall clock when it published (u64 LE)
//! 32     8    clock_offset_ns: the sender's wall − monotonic clock (i64 LE); a stamp `t` of the
//!             payload's FrameHeader is at wall time `t + clock_offset_ns` on the sender
//! 40     8    reserved (0)
//! 48     n    type name (ASCII)
//! 48+n   ...  payload
//! ```
//!
//! A reader refuses a different magic, wire version or type name with an error that names
//! both versions, and a payload shorter than the type's fixed part or than its own entry count
//! says, or longer than the type. Decoding writes into a caller's value (a loaned iceoryx2
//! sample), so nothing is allocated per sample.
//!
//! ```
//! use rcmot_net::wire::{self, Envelope};
//! let mut tracks = Box::new(shm_types::Tracks::EMPTY);
//! tracks.push(shm_types::Track { id: 7, x_m: 1.5, ..Default::default() });
//! let mut buf = Vec::with_capacity(wire::max_message_len::<shm_types::Tracks>());
//! wire::encode(&*tracks, &Envelope { seq: 3, t_sent_ns: 10, clock_offset_ns: -4 }, &mut buf);
//! assert_eq!(buf.len(), 48 + "rcmot.Tracks.v1".len() + 120 + 40);
//! let mut out = Box::new(shm_types::Tracks::EMPTY);
//! let env = wire::decode(&buf, &mut *out).unwrap();
//! assert_eq!((env.seq, out.tracks[0].id), (3, 7));
//! ```

use shm_types::{Calibration, CameraDetections, FrameHeader, RadarDetections, SiteTracks, Tracks};

/// First four bytes of every message.
pub const MAGIC: [u8; 4] = *b"RCMW";
/// Version of the envelope layout above.
pub const WIRE_VERSION: u16 = 1;
/// Envelope size before the type name.
pub const ENVELOPE_LEN: usize = 48;
/// Longest type name.
pub const MAX_TYPE_NAME: usize = 64;

/// The envelope fields a sender sets.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Envelope {
    /// Per (rig, channel) sample counter of the sender.
    pub seq: u64,
    /// The sender's wall clock at publish (ns since the Unix epoch).
    pub t_sent_ns: u64,
    /// The sender's wall − monotonic clock (ns): converts the payload's monotonic stamps.
    pub clock_offset_ns: i64,
}

/// Errors of [`decode`] and [`peek`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Shorter than the envelope, or than the type name / payload it announces.
    #[error("truncated message: {len} bytes, the {what} needs {need}")]
    Truncated {
        /// Bytes received.
        len: usize,
        /// What did not fit.
        what: &'static str,
        /// Bytes needed.
        need: usize,
    },
    /// Not an rcmot message.
    #[error("not an rcmot wire message (magic {found:02x?}, expected \"RCMW\")")]
    Magic {
        /// The first bytes.
        found: [u8; 4],
    },
    /// The envelope has another version.
    #[error("wire version {found} received, this build reads wire version {expected}")]
    Version {
        /// The sender's version.
        found: u16,
        /// Ours.
        expected: u16,
    },
    /// Another message type or another version of it.
    #[error("message type {found} received, this build reads {expected}")]
    Type {
        /// The sender's type name (lossy UTF-8).
        found: String,
        /// Ours.
        expected: &'static str,
    },
    /// The type name field is empty, too long or not ASCII.
    #[error("bad type name field ({0})")]
    TypeName(&'static str),
    /// The payload length does not fit the type.
    #[error("{type_name}: payload of {len} bytes, {why}")]
    Payload {
        /// Type.
        type_name: &'static str,
        /// Payload bytes.
        len: usize,
        /// What is wrong.
        why: String,
    },
}

/// A fixed-layout rcmot message that may cross hosts.
///
/// # Safety
/// The implementor is `#[repr(C)]` plain data for which every byte pattern of its size is a
/// valid value (what [`rcmot_ipc::Pod`] promises), and [`WireType::used_len`] never exceeds its
/// size.
pub unsafe trait WireType: rcmot_ipc::Pod {
    /// The versioned type name (the iceoryx2 type name).
    const TYPE_NAME: &'static str;
    /// Bytes before the first list entry (the part always sent).
    const FIXED_LEN: usize;
    /// Size of one list entry (0: not a list, the whole value is sent).
    const ENTRY_LEN: usize;
    /// List capacity.
    const CAPACITY: usize;
    /// Valid list entries.
    fn entries(&self) -> usize;
    /// The frame header.
    fn frame(&self) -> &FrameHeader;
    /// Bytes that carry information: the fixed part and the valid entries.
    fn used_len(&self) -> usize {
        if Self::ENTRY_LEN == 0 {
            size_of::<Self>()
        } else {
            Self::FIXED_LEN + self.entries().min(Self::CAPACITY) * Self::ENTRY_LEN
        }
    }
}

macro_rules! wire_list {
    ($t:ty, $name:literal, $field:ident, $count:ident, $cap:expr) => {
        // SAFETY: `$t` is `#[repr(C)]` plain data (it implements `Pod`); `used_len` is capped
        // at `FIXED_LEN + CAPACITY · ENTRY_LEN == size_of::<$t>()` (asserted below).
        unsafe impl WireType for $t {
            const TYPE_NAME: &'static str = $name;
            const FIXED_LEN: usize = core::mem::offset_of!($t, $field);
            const ENTRY_LEN: usize = {
                let whole = size_of::<$t>() - core::mem::offset_of!($t, $field);
                whole / $cap
            };
            const CAPACITY: usize = $cap;
            fn entries(&self) -> usize {
                self.$count as usize
            }
            fn frame(&self) -> &FrameHeader {
                &self.frame
            }
        }
        const _: () = assert!(
            <$t as WireType>::FIXED_LEN + <$t as WireType>::CAPACITY * <$t as WireType>::ENTRY_LEN
                == size_of::<$t>()
        );
    };
}

wire_list!(
    Tracks,
    "rcmot.Tracks.v1",
    tracks,
    count,
    shm_types::MAX_TRACKS
);
wire_list!(
    SiteTracks,
    "rcmot.SiteTracks.v1",
    tracks,
    count,
    shm_types::MAX_SITE_TRACKS
);
wire_list!(
    RadarDetections,
    "rcmot.RadarDetections.v1",
    detections,
    count,
    shm_types::MAX_RADAR_DETECTIONS
);
wire_list!(
    CameraDetections,
    "rcmot.CameraDetections.v1",
    detections,
    count,
    shm_types::MAX_CAMERA_DETECTIONS
);

// SAFETY: `Calibration` is `#[repr(C)]` plain data (it implements `Pod`); it is sent whole.
unsafe impl WireType for Calibration {
    const TYPE_NAME: &'static str = "rcmot.Calibration.v1";
    const FIXED_LEN: usize = size_of::<Calibration>();
    const ENTRY_LEN: usize = 0;
    const CAPACITY: usize = 0;
    fn entries(&self) -> usize {
        0
    }
    fn frame(&self) -> &FrameHeader {
        &self.frame
    }
}

/// Largest encoded message of `T` (reserve this once per buffer).
pub const fn max_message_len<T: WireType>() -> usize {
    ENVELOPE_LEN + MAX_TYPE_NAME + size_of::<T>()
}

fn bytes_of<T: rcmot_ipc::Pod>(v: &T) -> &[u8] {
    // SAFETY: `T: Pod` is plain data without padding-dependent invariants; reading its bytes is
    // valid for its size.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// Encodes `value` into `out` (cleared first; no allocation once `out` has
/// [`max_message_len`] capacity).
pub fn encode<T: WireType>(value: &T, env: &Envelope, out: &mut Vec<u8>) {
    let name = T::TYPE_NAME.as_bytes();
    let used = value.used_len().min(size_of::<T>());
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    out.push(name.len() as u8);
    out.push(0);
    out.extend_from_slice(&(used as u32).to_le_bytes());
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(&env.seq.to_le_bytes());
    out.extend_from_slice(&env.t_sent_ns.to_le_bytes());
    out.extend_from_slice(&env.clock_offset_ns.to_le_bytes());
    out.extend_from_slice(&[0; 8]);
    out.extend_from_slice(name);
    out.extend_from_slice(&bytes_of(value)[..used]);
}

/// What [`peek`] reads without decoding the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header<'a> {
    /// The envelope.
    pub envelope: Envelope,
    /// The type name.
    pub type_name: &'a str,
    /// The payload bytes.
    pub payload: &'a [u8],
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Checks the envelope (magic, version, lengths) and returns it with the type name and payload.
pub fn peek(bytes: &[u8]) -> Result<Header<'_>, WireError> {
    if bytes.len() < ENVELOPE_LEN {
        return Err(WireError::Truncated {
            len: bytes.len(),
            what: "envelope",
            need: ENVELOPE_LEN,
        });
    }
    let mut magic = [0u8; 4];
    magic.copy_from_slice(&bytes[..4]);
    if magic != MAGIC {
        return Err(WireError::Magic { found: magic });
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != WIRE_VERSION {
        return Err(WireError::Version {
            found: version,
            expected: WIRE_VERSION,
        });
    }
    let name_len = usize::from(bytes[6]);
    if name_len == 0 || name_len > MAX_TYPE_NAME {
        return Err(WireError::TypeName("length outside 1..=64"));
    }
    let payload_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
    let need = ENVELOPE_LEN + name_len;
    if bytes.len() < need {
        return Err(WireError::Truncated {
            len: bytes.len(),
            what: "type name",
            need,
        });
    }
    let name = std::str::from_utf8(&bytes[ENVELOPE_LEN..need])
        .ok()
        .filter(|s| s.is_ascii())
        .ok_or(WireError::TypeName("not ASCII"))?;
    if bytes.len() != need + payload_len {
        return Err(if bytes.len() < need + payload_len {
            WireError::Truncated {
                len: bytes.len(),
                what: "announced payload",
                need: need + payload_len,
            }
        } else {
            WireError::Payload {
                type_name: "message",
                len: bytes.len() - need,
                why: format!("but the envelope announces {payload_len}"),
            }
        });
    }
    Ok(Header {
        envelope: Envelope {
            seq: u64_at(bytes, 16),
            t_sent_ns: u64_at(bytes, 24),
            clock_offset_ns: u64_at(bytes, 32) as i64,
        },
        type_name: name,
        payload: &bytes[need..],
    })
}

/// Decodes a message of type `T` into `out` (every byte of `out` is written: the bytes after
/// the sent prefix are zeroed). Refuses another type or version, and a payload that does not
/// fit `T`.
pub fn decode<T: WireType>(bytes: &[u8], out: &mut T) -> Result<Envelope, WireError> {
    let h = peek(bytes)?;
    if h.type_name != T::TYPE_NAME {
        return Err(WireError::Type {
            found: h.type_name.to_owned(),
            expected: T::TYPE_NAME,
        });
    }
    let len = h.payload.len();
    let size = size_of::<T>();
    if len < T::FIXED_LEN || len > size {
        return Err(WireError::Payload {
            type_name: T::TYPE_NAME,
            len,
            why: format!("the type needs {} to {size}", T::FIXED_LEN),
        });
    }
    // SAFETY: `out` is a valid, exclusively borrowed `T` of `size` bytes; every byte pattern is
    // a valid `T` (`WireType` safety contract), so writing any bytes into it is sound.
    let dst = unsafe { std::slice::from_raw_parts_mut((out as *mut T).cast::<u8>(), size) };
    dst[..len].copy_from_slice(h.payload);
    dst[len..].fill(0);
    if T::ENTRY_LEN > 0 {
        let entries = out.entries();
        if entries > T::CAPACITY {
            return Err(WireError::Payload {
                type_name: T::TYPE_NAME,
                len,
                why: format!("count {entries} exceeds the capacity {}", T::CAPACITY),
            });
        }
        let need = T::FIXED_LEN + entries * T::ENTRY_LEN;
        if len < need {
            return Err(WireError::Payload {
                type_name: T::TYPE_NAME,
                len,
                why: format!("count {entries} needs {need}"),
            });
        }
    }
    Ok(h.envelope)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{MAX_TRACKS, Track};

    fn tracks(n: usize) -> Box<Tracks> {
        let mut t = Box::new(Tracks::EMPTY);
        t.frame.seq = 42;
        for i in 0..n {
            t.push(Track {
                id: i as u64 + 1,
                x_m: i as f32,
                ..Default::default()
            });
        }
        t
    }

    fn encoded(n: usize) -> Vec<u8> {
        let mut buf = Vec::new();
        encode(
            &*tracks(n),
            &Envelope {
                seq: 9,
                t_sent_ns: 123,
                clock_offset_ns: -77,
            },
            &mut buf,
        );
        buf
    }

    #[test]
    fn round_trip_every_count() {
        for n in [0, 1, 5, MAX_TRACKS] {
            let buf = encoded(n);
            assert_eq!(buf.len(), ENVELOPE_LEN + 15 + 120 + 40 * n);
            let mut out = Box::new(Tracks::EMPTY);
            out.count = 99; // overwritten
            let env = decode(&buf, &mut *out).unwrap();
            assert_eq!(env.seq, 9);
            assert_eq!(env.t_sent_ns, 123);
            assert_eq!(env.clock_offset_ns, -77);
            assert_eq!(*out, *tracks(n));
        }
    }

    #[test]
    fn layout_of_the_envelope_is_pinned() {
        let buf = encoded(1);
        assert_eq!(&buf[..4], b"RCMW");
        assert_eq!(u16::from_le_bytes([buf[4], buf[5]]), 1);
        assert_eq!(buf[6] as usize, "rcmot.Tracks.v1".len());
        assert_eq!(&buf[48..63], b"rcmot.Tracks.v1");
        assert_eq!(u64_at(&buf, 16), 9);
    }

    #[test]
    fn another_type_version_is_refused_naming_both() {
        let mut buf = encoded(2);
        buf[48 + 14] = b'2'; // rcmot.Tracks.v2
        let e = decode(&buf, &mut *Box::new(Tracks::EMPTY)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "message type rcmot.Tracks.v2 received, this build reads rcmot.Tracks.v1"
        );
        let e = decode(
            &encoded(1),
            &mut *Box::new(SiteTracks {
                frame: FrameHeader::default(),
                t_site_ns: 0,
                rigs_live: 0,
                count: 0,
                overflow: 0,
                rigs_clock_suspect: 0,
                tracks: [Default::default(); shm_types::MAX_SITE_TRACKS],
            }),
        )
        .unwrap_err();
        assert!(matches!(e, WireError::Type { .. }), "{e}");
    }

    #[test]
    fn another_wire_version_is_refused_naming_both() {
        let mut buf = encoded(2);
        buf[4] = 2;
        let e = decode(&buf, &mut *Box::new(Tracks::EMPTY)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "wire version 2 received, this build reads wire version 1"
        );
    }

    #[test]
    fn truncated_and_inconsistent_payloads_are_refused() {
        let buf = encoded(3);
        let mut out = Box::new(Tracks::EMPTY);
        for cut in [0, 10, 47, 50, 63, 100, buf.len() - 1] {
            assert!(decode(&buf[..cut], &mut *out).is_err(), "cut {cut}");
        }
        // A count that the payload does not hold: announce 3 tracks' bytes but claim 10.
        let mut bad = buf.clone();
        let count_at = ENVELOPE_LEN + 15 + 108;
        bad[count_at] = 10;
        let e = decode(&bad, &mut *out).unwrap_err();
        assert!(e.to_string().contains("count 10 needs"), "{e}");
        // A count beyond the capacity.
        let mut bad = encoded(MAX_TRACKS);
        bad[count_at] = 200;
        let e = decode(&bad, &mut *out).unwrap_err();
        assert!(e.to_string().contains("exceeds the capacity"), "{e}");
        // Garbage.
        let e = decode(&[0u8; 100], &mut *out).unwrap_err();
        assert!(matches!(e, WireError::Magic { .. }));
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..400)) {
            let mut out = Box::new(Tracks::EMPTY);
            let _ = decode(&bytes, &mut *out);
        }

        #[test]
        fn corrupted_messages_never_panic(at in 0usize..400, byte in proptest::num::u8::ANY, n in 0usize..6) {
            let mut buf = encoded(n);
            let i = at % buf.len();
            buf[i] = byte;
            let mut out = Box::new(Tracks::EMPTY);
            if decode(&buf, &mut *out).is_ok() {
                proptest::prop_assert!(out.count as usize <= MAX_TRACKS);
            }
        }
    }
}
