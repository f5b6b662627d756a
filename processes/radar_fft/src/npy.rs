//! Minimal `.npy` (format 1.0) writer for complex64 tensors (RADDet-style RAD export).
//!
//! ```
//! use shm_types::C32;
//! let dir = tempfile::tempdir().unwrap();
//! let p = dir.path().join("x.npy");
//! rcmot_radar_fft::npy::write_c64(&p, &[1, 2], &[C32::new(1.0, 2.0), C32::new(3.0, 4.0)]).unwrap();
//! let bytes = std::fs::read(&p).unwrap();
//! assert_eq!(&bytes[..6], b"\x93NUMPY");
//! assert_eq!(bytes.len() % 64, 16); // 64-byte aligned header + 16 data bytes
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};

use shm_types::C32;

/// Errors of [`write_c64`].
#[derive(Debug, thiserror::Error)]
pub enum NpyWriteError {
    /// The shape does not match the data length.
    #[error("{path}: shape {shape:?} holds {expected} elements but {got} were given")]
    Shape {
        /// Output file.
        path: PathBuf,
        /// The shape.
        shape: Vec<usize>,
        /// Elements implied by the shape.
        expected: usize,
        /// Elements given.
        got: usize,
    },
    /// Creating or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// Output file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The `.npy` 1.0 header for a C-order complex64 array of `shape` (padded to 64 bytes).
pub fn header_c64(shape: &[usize]) -> Vec<u8> {
    let dims = match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!("{{'descr': '<c8', 'fortran_order': False, 'shape': {dims}, }}");
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    dict.push('\n');
    let mut h = Vec::with_capacity(10 + dict.len());
    h.extend_from_slice(b"\x93NUMPY\x01\x00");
    h.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h
}

/// Writes `data` (C order, `shape`) as a complex64 `.npy` file.
pub fn write_c64(
    path: impl AsRef<Path>,
    shape: &[usize],
    data: &[C32],
) -> Result<(), NpyWriteError> {
    let path = path.as_ref();
    let expected: usize = shape.iter().product();
    if expected != data.len() {
        return Err(NpyWriteError::Shape {
            path: path.to_path_buf(),
            shape: shape.to_vec(),
            expected,
            got: data.len(),
        });
    }
    let io = |source| NpyWriteError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(&header_c64(shape)).map_err(io)?;
    #[cfg(target_endian = "little")]
    {
        // SAFETY: C32 is `#[repr(C)]` two f32 without padding; on a little-endian target its
        // bytes are exactly numpy's `<c8` layout. The byte view lives only for this call.
        let bytes = unsafe {
            std::slice::from_raw_parts(data.as_ptr().cast::<u8>(), std::mem::size_of_val(data))
        };
        f.write_all(bytes).map_err(io)?;
    }
    #[cfg(not(target_endian = "little"))]
    {
        let mut w = std::io::BufWriter::new(&mut f);
        for c in data {
            w.write_all(&c.re.to_le_bytes()).map_err(io)?;
            w.write_all(&c.im.to_le_bytes()).map_err(io)?;
        }
        w.flush().map_err(io)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_readable() {
        let h = header_c64(&[256, 256, 64]);
        assert_eq!(h.len() % 64, 0);
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(
            text.starts_with("{'descr': '<c8', 'fortran_order': False, 'shape': (256, 256, 64), }")
        );
        assert!(text.ends_with('\n'));
        assert!(
            std::str::from_utf8(&header_c64(&[3])[10..])
                .unwrap()
                .contains("(3,)")
        );
    }

    #[test]
    fn shape_mismatch_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_c64(dir.path().join("a.npy"), &[2, 2], &[C32::default(); 3]).unwrap_err();
        assert!(e.to_string().contains("4 elements"), "{e}");
    }
}
