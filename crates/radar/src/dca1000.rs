//! DCA1000 raw capture (`.bin`) format for the xWR1843 in complex mode over 2 LVDS lanes.
//!
//! The file is a stream of little-endian `int16` in groups of four `[I(n), I(n+1), Q(n), Q(n+1)]`
//! (8 bytes per two complex samples). After de-interleaving, one frame is
//! `adc_frame_bytes` long and reshapes to `(chirps_per_frame, rx, samples)` with chirps in
//! transmit order, i.e. exactly the C order of [`shm_types::CI16`] slices used by `AdcFrame`.
//!
//! ```
//! use rcmot_radar::dca1000::{decode_frame, encode_frame};
//! use shm_types::CI16;
//! let frame = [CI16 { re: 1, im: -1 }, CI16 { re: 2, im: -2 }];
//! let mut bytes = [0u8; 8];
//! encode_frame(&frame, &mut bytes).unwrap();
//! assert_eq!(bytes, [1, 0, 2, 0, 0xff, 0xff, 0xfe, 0xff]); // I0 I1 Q0 Q1
//! let mut back = [CI16::default(); 2];
//! decode_frame(&bytes, &mut back).unwrap();
//! assert_eq!(back, frame);
//! ```

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use shm_types::CI16;

/// Bytes of one 2-lane group: two complex samples.
pub const GROUP_BYTES: usize = 8;
/// Largest frame a [`BinReader`] opens (4 GiB; `RadarConfig` keeps real profiles far below,
/// under its tensor ceiling).
pub const MAX_FRAME_BYTES: usize = 1 << 32;

/// Errors of decoding/encoding one frame in memory.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CodecError {
    /// The byte buffer does not hold exactly `4 × samples` bytes.
    #[error("frame buffer holds {bytes} bytes but {samples} complex samples need {needed}")]
    SizeMismatch {
        /// Bytes given.
        bytes: usize,
        /// Complex samples in the sample buffer.
        samples: usize,
        /// Bytes needed (4 per complex sample).
        needed: usize,
    },
    /// The 2-lane format stores samples in pairs: an odd count cannot be encoded.
    #[error("{samples} complex samples per frame: the 2-lane DCA1000 format needs an even count")]
    OddSampleCount {
        /// Complex samples per frame.
        samples: usize,
    },
}

fn check(bytes: usize, samples: usize) -> Result<(), CodecError> {
    if !samples.is_multiple_of(2) {
        return Err(CodecError::OddSampleCount { samples });
    }
    if bytes != samples * 4 {
        return Err(CodecError::SizeMismatch {
            bytes,
            samples,
            needed: samples * 4,
        });
    }
    Ok(())
}

/// De-interleaves one frame of raw bytes into complex samples (no allocation).
pub fn decode_frame(bytes: &[u8], out: &mut [CI16]) -> Result<(), CodecError> {
    check(bytes.len(), out.len())?;
    for (g, pair) in bytes.chunks_exact(GROUP_BYTES).zip(out.chunks_exact_mut(2)) {
        let v = |i: usize| i16::from_le_bytes([g[2 * i], g[2 * i + 1]]);
        pair[0] = CI16 { re: v(0), im: v(2) };
        pair[1] = CI16 { re: v(1), im: v(3) };
    }
    Ok(())
}

/// Interleaves complex samples into raw 2-lane bytes (no allocation).
pub fn encode_frame(samples: &[CI16], out: &mut [u8]) -> Result<(), CodecError> {
    check(out.len(), samples.len())?;
    for (g, pair) in out
        .chunks_exact_mut(GROUP_BYTES)
        .zip(samples.chunks_exact(2))
    {
        g[0..2].copy_from_slice(&pair[0].re.to_le_bytes());
        g[2..4].copy_from_slice(&pair[1].re.to_le_bytes());
        g[4..6].copy_from_slice(&pair[0].im.to_le_bytes());
        g[6..8].copy_from_slice(&pair[1].im.to_le_bytes());
    }
    Ok(())
}

/// Errors of [`BinReader`].
#[derive(Debug, thiserror::Error)]
pub enum BinReadError {
    /// The file could not be opened, sized, read or seeked.
    #[error("{path}: {op}: {source}")]
    Io {
        /// The capture file.
        path: PathBuf,
        /// What was being done.
        op: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The frame size is not usable with this format.
    #[error("{path}: {source}")]
    Format {
        /// The capture file.
        path: PathBuf,
        /// Why.
        source: CodecError,
    },
    /// The caller's buffer does not hold one frame.
    #[error("{path}: output buffer has {got} samples, a frame has {frame_samples}")]
    BufferSize {
        /// The capture file.
        path: PathBuf,
        /// Samples in the caller's buffer.
        got: usize,
        /// Samples per frame.
        frame_samples: usize,
    },
    /// The frame size is beyond [`MAX_FRAME_BYTES`] (checked before allocating its buffer).
    #[error("{path}: frames of {frame_bytes} bytes exceed the {MAX_FRAME_BYTES}-byte limit")]
    FrameTooLarge {
        /// The capture file.
        path: PathBuf,
        /// The frame size asked for.
        frame_bytes: usize,
    },
    /// The requested frame lies beyond the end of the file.
    #[error("{path}: frame {frame} requested but the file holds {frames} complete frames")]
    OutOfRange {
        /// The capture file.
        path: PathBuf,
        /// Requested frame.
        frame: u64,
        /// Complete frames in the file.
        frames: u64,
    },
}

/// What [`BinReader::read_frame`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameRead {
    /// A complete frame was decoded.
    Complete {
        /// Frame index in the file.
        index: u64,
    },
    /// The file ends inside this frame: the bytes present were decoded, the rest zero-filled.
    Truncated {
        /// Frame index in the file.
        index: u64,
        /// Bytes of the frame present in the file.
        bytes_present: usize,
        /// Bytes of the frame that were missing (zero-filled).
        bytes_missing: usize,
    },
    /// No more data.
    End,
}

/// Frame-by-frame reader of a DCA1000 `.bin` capture, decoding into caller buffers.
///
/// Holds one raw frame buffer, allocated at open; reading a frame allocates nothing.
#[derive(Debug)]
pub struct BinReader {
    path: PathBuf,
    file: File,
    frame_bytes: usize,
    file_bytes: u64,
    next: u64,
    raw: Vec<u8>,
}

impl BinReader {
    /// Opens `path` for frames of `frame_bytes` bytes (`RadarConfig::adc_frame_bytes`).
    pub fn open(path: impl AsRef<Path>, frame_bytes: usize) -> Result<Self, BinReadError> {
        let path = path.as_ref().to_path_buf();
        if frame_bytes == 0 || !frame_bytes.is_multiple_of(GROUP_BYTES) {
            return Err(BinReadError::Format {
                path,
                source: CodecError::OddSampleCount {
                    samples: frame_bytes / 4,
                },
            });
        }
        if frame_bytes > MAX_FRAME_BYTES {
            return Err(BinReadError::FrameTooLarge { path, frame_bytes });
        }
        let io = |op| {
            let path = path.clone();
            move |source| BinReadError::Io { path, op, source }
        };
        let file = File::open(&path).map_err(io("open"))?;
        let file_bytes = file.metadata().map_err(io("stat"))?.len();
        Ok(Self {
            raw: vec![0; frame_bytes],
            path,
            file,
            frame_bytes,
            file_bytes,
            next: 0,
        })
    }

    /// The capture path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes per frame.
    pub fn frame_bytes(&self) -> usize {
        self.frame_bytes
    }

    /// Complex samples per frame.
    pub fn frame_samples(&self) -> usize {
        self.frame_bytes / 4
    }

    /// Size of the file in bytes.
    pub fn file_bytes(&self) -> u64 {
        self.file_bytes
    }

    /// Complete frames in the file.
    pub fn complete_frames(&self) -> u64 {
        self.file_bytes / self.frame_bytes as u64
    }

    /// Bytes after the last complete frame (a truncated last frame if non-zero).
    pub fn trailing_bytes(&self) -> usize {
        (self.file_bytes % self.frame_bytes as u64) as usize
    }

    /// Index of the frame the next [`read_frame`](Self::read_frame) returns.
    pub fn position(&self) -> u64 {
        self.next
    }

    /// Moves to frame `index` (≤ complete frames; a truncated last frame is also addressable).
    pub fn seek_frame(&mut self, index: u64) -> Result<(), BinReadError> {
        let last = self.complete_frames() + u64::from(self.trailing_bytes() > 0);
        if index > last {
            return Err(BinReadError::OutOfRange {
                path: self.path.clone(),
                frame: index,
                frames: self.complete_frames(),
            });
        }
        self.file
            .seek(SeekFrom::Start(index * self.frame_bytes as u64))
            .map_err(|source| BinReadError::Io {
                path: self.path.clone(),
                op: "seek",
                source,
            })?;
        self.next = index;
        Ok(())
    }

    /// Reads the next frame into `out` (`frame_samples()` long).
    pub fn read_frame(&mut self, out: &mut [CI16]) -> Result<FrameRead, BinReadError> {
        if out.len() != self.frame_samples() {
            return Err(BinReadError::BufferSize {
                path: self.path.clone(),
                got: out.len(),
                frame_samples: self.frame_samples(),
            });
        }
        let mut filled = 0;
        while filled < self.frame_bytes {
            match self.file.read(&mut self.raw[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(BinReadError::Io {
                        path: self.path.clone(),
                        op: "read",
                        source,
                    });
                }
            }
        }
        if filled == 0 {
            return Ok(FrameRead::End);
        }
        let index = self.next;
        self.next += 1;
        self.raw[filled..].fill(0);
        decode_frame(&self.raw, out).map_err(|source| BinReadError::Format {
            path: self.path.clone(),
            source,
        })?;
        if filled < self.frame_bytes {
            tracing::warn!(
                "{}: frame {index} truncated: {filled} of {} bytes present, rest zero-filled",
                self.path.display(),
                self.frame_bytes
            );
            return Ok(FrameRead::Truncated {
                index,
                bytes_present: filled,
                bytes_missing: self.frame_bytes - filled,
            });
        }
        Ok(FrameRead::Complete { index })
    }

    /// Reads the raw (still interleaved) bytes of the next frame into `out`
    /// (`frame_bytes()` long); returns the bytes present (0 at the end of the file).
    pub fn read_raw(&mut self, out: &mut [u8]) -> Result<usize, BinReadError> {
        if out.len() != self.frame_bytes {
            return Err(BinReadError::BufferSize {
                path: self.path.clone(),
                got: out.len() / 4,
                frame_samples: self.frame_samples(),
            });
        }
        let mut filled = 0;
        while filled < out.len() {
            match self.file.read(&mut out[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(BinReadError::Io {
                        path: self.path.clone(),
                        op: "read",
                        source,
                    });
                }
            }
        }
        if filled > 0 {
            self.next += 1;
        }
        Ok(filled)
    }
}

/// Errors of [`BinWriter`].
#[derive(Debug, thiserror::Error)]
pub enum BinWriteError {
    /// Creating or writing the file failed.
    #[error("{path}: {op}: {source}")]
    Io {
        /// The capture file.
        path: PathBuf,
        /// What was being done.
        op: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The frame does not have the size given at creation, or cannot be encoded.
    #[error("{path}: frame {frame}: {source}")]
    Format {
        /// The capture file.
        path: PathBuf,
        /// Index of the frame being written.
        frame: u64,
        /// Why.
        source: CodecError,
    },
}

/// Writes frames of complex samples as a DCA1000 `.bin` capture.
#[derive(Debug)]
pub struct BinWriter {
    path: PathBuf,
    out: BufWriter<File>,
    raw: Vec<u8>,
    frames: u64,
}

impl BinWriter {
    /// Creates (truncates) `path` for frames of `frame_samples` complex samples.
    pub fn create(path: impl AsRef<Path>, frame_samples: usize) -> Result<Self, BinWriteError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| BinWriteError::Io {
            path: path.clone(),
            op: "create",
            source,
        })?;
        Ok(Self {
            path,
            out: BufWriter::with_capacity(1 << 20, file),
            raw: vec![0; frame_samples * 4],
            frames: 0,
        })
    }

    /// Appends one frame.
    pub fn write_frame(&mut self, frame: &[CI16]) -> Result<(), BinWriteError> {
        encode_frame(frame, &mut self.raw).map_err(|source| BinWriteError::Format {
            path: self.path.clone(),
            frame: self.frames,
            source,
        })?;
        self.out
            .write_all(&self.raw)
            .map_err(|source| BinWriteError::Io {
                path: self.path.clone(),
                op: "write",
                source,
            })?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Flushes and closes the file.
    pub fn finish(mut self) -> Result<u64, BinWriteError> {
        self.out.flush().map_err(|source| BinWriteError::Io {
            path: self.path.clone(),
            op: "flush",
            source,
        })?;
        Ok(self.frames)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(n: usize, k: i16) -> Vec<CI16> {
        (0..n)
            .map(|i| CI16 {
                re: (i as i16).wrapping_mul(3).wrapping_add(k),
                im: -(i as i16).wrapping_add(k),
            })
            .collect()
    }

    #[test]
    fn group_layout_is_i_i_q_q() {
        let s = [CI16 { re: 10, im: 20 }, CI16 { re: 11, im: 21 }];
        let mut b = [0u8; 8];
        encode_frame(&s, &mut b).unwrap();
        let w: Vec<i16> = b
            .chunks_exact(2)
            .map(|c| i16::from_le_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(w, vec![10, 11, 20, 21]);
    }

    #[test]
    fn size_errors() {
        let mut out = [CI16::default(); 4];
        assert!(matches!(
            decode_frame(&[0u8; 8], &mut out),
            Err(CodecError::SizeMismatch { needed: 16, .. })
        ));
        let mut out3 = [CI16::default(); 3];
        assert!(matches!(
            decode_frame(&[0u8; 12], &mut out3),
            Err(CodecError::OddSampleCount { samples: 3 })
        ));
    }

    #[test]
    fn file_round_trip_and_truncation() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("adc.bin");
        let n = 64;
        let mut w = BinWriter::create(&p, n).unwrap();
        let frames: Vec<Vec<CI16>> = (0..3).map(|k| ramp(n, k * 100)).collect();
        for f in &frames {
            w.write_frame(f).unwrap();
        }
        assert!(w.write_frame(&ramp(n + 2, 0)).is_err());
        assert_eq!(w.finish().unwrap(), 3);

        let mut r = BinReader::open(&p, n * 4).unwrap();
        assert_eq!(r.complete_frames(), 3);
        let mut buf = vec![CI16::default(); n];
        for (i, f) in frames.iter().enumerate() {
            assert_eq!(
                r.read_frame(&mut buf).unwrap(),
                FrameRead::Complete { index: i as u64 }
            );
            assert_eq!(&buf, f);
        }
        assert_eq!(r.read_frame(&mut buf).unwrap(), FrameRead::End);
        r.seek_frame(1).unwrap();
        r.read_frame(&mut buf).unwrap();
        assert_eq!(buf, frames[1]);
        assert!(r.seek_frame(9).is_err());

        // Chop the file inside frame 2: 100 of 256 bytes remain.
        let f = std::fs::OpenOptions::new().write(true).open(&p).unwrap();
        f.set_len(2 * 256 + 100).unwrap();
        let mut r = BinReader::open(&p, n * 4).unwrap();
        assert_eq!(r.complete_frames(), 2);
        assert_eq!(r.trailing_bytes(), 100);
        r.seek_frame(2).unwrap();
        let got = r.read_frame(&mut buf).unwrap();
        assert_eq!(
            got,
            FrameRead::Truncated {
                index: 2,
                bytes_present: 100,
                bytes_missing: 156
            }
        );
        // 100 bytes = 12 full groups (24 samples) + 4 bytes (I of samples 24, 25).
        assert_eq!(&buf[..24], &frames[2][..24]);
        assert_eq!(buf[24].re, frames[2][24].re);
        assert_eq!(buf[24].im, 0);
        assert!(buf[26..].iter().all(|s| *s == CI16::default()));
        assert_eq!(r.read_frame(&mut buf).unwrap(), FrameRead::End);
        assert!(matches!(
            r.read_frame(&mut buf[..2]),
            Err(BinReadError::BufferSize { .. })
        ));
    }

    #[test]
    fn missing_file_names_path() {
        let e = BinReader::open("/nonexistent/adc.bin", 8)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/adc.bin"), "{e}");
    }

    #[test]
    fn absurd_frame_size_is_refused_before_allocating() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("adc.bin");
        std::fs::write(&p, [0u8; 64]).unwrap();
        let e = BinReader::open(&p, usize::MAX & !7).unwrap_err();
        assert!(matches!(e, BinReadError::FrameTooLarge { .. }), "{e}");
        assert!(e.to_string().contains("adc.bin"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(crate::fuzz::config(2000))]

        /// Arbitrary bytes and buffer sizes: decoded or a size error, never a panic.
        #[test]
        fn decode_arbitrary_bytes(b in proptest::collection::vec(proptest::num::u8::ANY, 0..300), n in 0usize..100) {
            let mut out = vec![CI16::default(); n];
            match decode_frame(&b, &mut out) {
                Ok(()) => proptest::prop_assert!(b.len() == 4 * n && n % 2 == 0),
                Err(e) => proptest::prop_assert!(!e.to_string().is_empty()),
            }
        }

        /// Arbitrary file contents and frame sizes: every byte of the file comes back once in
        /// frame order, a short tail as one truncated frame, then the end; seeking past it fails.
        #[test]
        fn reader_on_arbitrary_files(
            content in proptest::collection::vec(proptest::num::u8::ANY, 0..3000),
            frame_bytes in 0usize..1200,
            seek in 0u64..20,
        ) {
            let dir = tempfile::tempdir().unwrap();
            let p = dir.path().join("adc.bin");
            std::fs::write(&p, &content).unwrap();
            let mut r = match BinReader::open(&p, frame_bytes) {
                Ok(r) => r,
                Err(e) => {
                    proptest::prop_assert!(frame_bytes == 0 || frame_bytes % GROUP_BYTES != 0, "{e}");
                    return Ok(());
                }
            };
            let mut out = vec![CI16::default(); r.frame_samples()];
            let mut raw = vec![0u8; frame_bytes];
            let mut frames = 0usize;
            loop {
                match r.read_frame(&mut out).unwrap() {
                    FrameRead::End => break,
                    FrameRead::Complete { index } => proptest::prop_assert_eq!(index as usize, frames),
                    FrameRead::Truncated { index, bytes_present, bytes_missing } => {
                        proptest::prop_assert_eq!(index as usize, frames);
                        proptest::prop_assert_eq!(bytes_present + bytes_missing, frame_bytes);
                        proptest::prop_assert_eq!(bytes_present, content.len() % frame_bytes);
                    }
                }
                // The decoded frame is the file's bytes (zero-padded).
                encode_frame(&out, &mut raw).unwrap();
                let chunk = &content[frames * frame_bytes..((frames + 1) * frame_bytes).min(content.len())];
                proptest::prop_assert_eq!(&raw[..chunk.len()], chunk);
                proptest::prop_assert!(raw[chunk.len()..].iter().all(|&b| b == 0));
                frames += 1;
            }
            proptest::prop_assert_eq!(frames, content.len().div_ceil(frame_bytes));
            proptest::prop_assert_eq!(r.seek_frame(seek).is_ok(), seek as usize <= frames);
        }
        #[test]
        fn codec_round_trip(v in proptest::collection::vec(proptest::num::i16::ANY, 0..64)) {
            let n = v.len() / 4 * 2;
            let s: Vec<CI16> = (0..n).map(|i| CI16 { re: v[2 * i], im: v[2 * i + 1] }).collect();
            let mut b = vec![0u8; n * 4];
            encode_frame(&s, &mut b).unwrap();
            let mut back = vec![CI16::default(); n];
            decode_frame(&b, &mut back).unwrap();
            proptest::prop_assert_eq!(back, s);
        }
    }
}
