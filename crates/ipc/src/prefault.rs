//! Pre-faulting a publisher's shared-memory data segment at start-up.
//!
//! A fresh iceoryx2 data segment is a tmpfs file mapped `MAP_SHARED`: its pages are allocated
//! on first write. For a 32 MiB RAD sample that is 8192 page faults, and in a VM each can cost
//! tens of microseconds (the host backs the page too): measured here, the FFT's first frame
//! took 336 ms instead of 7 ms and 8 ADC frames were dropped behind it. The publisher writes
//! each of its sample slots for the first time at a different frame, so the cost recurs until
//! every slot the queue depth uses has been touched.
//!
//! [`populate_mapping_of`] finds the mapping holding a given address in `/proc/self/maps` and
//! asks the kernel to populate all of it writable (`MADV_POPULATE_WRITE`, Linux ≥ 5.14), which
//! allocates and maps every page without changing its contents, so it is safe on a segment
//! subscribers already read. This runs once, before the first frame; the per-frame path is
//! unchanged.

use std::fmt;

/// What [`populate_mapping_of`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prefault {
    /// The whole mapping (`bytes` long) was populated.
    Mapping {
        /// Size of the populated mapping in bytes.
        bytes: usize,
    },
    /// The kernel cannot populate (no `MADV_POPULATE_WRITE`); only the caller's own range was
    /// touched by writing it.
    RangeOnly {
        /// Bytes touched.
        bytes: usize,
    },
}

impl Prefault {
    /// Bytes that are now resident.
    pub fn bytes(self) -> usize {
        match self {
            Self::Mapping { bytes } | Self::RangeOnly { bytes } => bytes,
        }
    }
}

/// Why pre-faulting failed (never fatal for a process: the frames still flow, slower at first).
#[derive(Debug)]
pub struct PrefaultError(String);

impl fmt::Display for PrefaultError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PrefaultError {}

/// Finds the `[start, end)` of the mapping holding `addr` in a `/proc/<pid>/maps` text.
pub fn mapping_containing(maps: &str, addr: usize) -> Option<(usize, usize)> {
    maps.lines().find_map(|line| {
        let range = line.split_whitespace().next()?;
        let (lo, hi) = range.split_once('-')?;
        let lo = usize::from_str_radix(lo, 16).ok()?;
        let hi = usize::from_str_radix(hi, 16).ok()?;
        (lo <= addr && addr < hi).then_some((lo, hi))
    })
}

/// Populates, writable, the whole mapping that holds `range` (a writable region this process
/// owns, e.g. a loaned sample). Without `MADV_POPULATE_WRITE` in the kernel it writes zeros to
/// `range` instead, one byte per page (the caller owns it; its contents are undefined anyway).
pub fn populate_mapping_of(range: &mut [u8]) -> Result<Prefault, PrefaultError> {
    let addr = range.as_mut_ptr() as usize;
    let maps = std::fs::read_to_string("/proc/self/maps")
        .map_err(|e| PrefaultError(format!("reading /proc/self/maps: {e}")))?;
    let (lo, hi) = mapping_containing(&maps, addr)
        .ok_or_else(|| PrefaultError(format!("no mapping holds address {addr:#x}")))?;
    // SAFETY: [lo, hi) is a mapping of this process (from /proc/self/maps, and it holds a live
    // borrow, so it cannot be unmapped meanwhile); MADV_POPULATE_WRITE only faults pages in,
    // it never changes their contents.
    let rc = unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_POPULATE_WRITE) };
    if rc == 0 {
        return Ok(Prefault::Mapping { bytes: hi - lo });
    }
    let err = std::io::Error::last_os_error();
    // EINVAL: a kernel without MADV_POPULATE_WRITE. ENOMEM: part of [lo, hi) is no longer
    // mapped as one region, because the mapping changed between reading /proc/self/maps and
    // the call (anonymous mappings are merged and split by the kernel as neighbours come and
    // go; an iceoryx2 segment does not move, but a caller's heap buffer can share a region
    // with other threads' allocations). Both fall back to touching the caller's own range.
    if !matches!(err.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOMEM)) {
        return Err(PrefaultError(format!(
            "madvise(MADV_POPULATE_WRITE) on {:#x}..{:#x}: {err}",
            lo, hi
        )));
    }
    // Older kernel: touch what we own.
    let page = page_size();
    for i in (0..range.len()).step_by(page) {
        // SAFETY: `i < range.len()`; a volatile write so the touch is not optimised away.
        unsafe { std::ptr::write_volatile(range.as_mut_ptr().add(i), 0) };
    }
    Ok(Prefault::RangeOnly { bytes: range.len() })
}

fn page_size() -> usize {
    // SAFETY: sysconf has no preconditions.
    let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    usize::try_from(p).ok().filter(|&p| p > 0).unwrap_or(4096)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_mapping_holding_an_address() {
        let maps = "\
55d0c0000000-55d0c0021000 r--p 00000000 08:01 123 /usr/bin/x
7f0000000000-7f0002000000 rw-s 00000000 00:1a 456 /dev/shm/iox2_data
7f0002000000-7f0002001000 rw-p 00000000 00:00 0
";
        assert_eq!(
            mapping_containing(maps, 0x7f0001000000),
            Some((0x7f0000000000, 0x7f0002000000))
        );
        assert_eq!(
            mapping_containing(maps, 0x7f0002000000),
            Some((0x7f0002000000, 0x7f0002001000))
        );
        assert_eq!(mapping_containing(maps, 0x10), None);
        assert_eq!(mapping_containing("garbage\n\n-", 0x10), None);
    }

    /// A shared mapping of a memory file, like an iceoryx2 data segment (a tmpfs file mapped
    /// `MAP_SHARED`). Unlike a heap buffer it is one region of its own that no other thread's
    /// allocations can merge with or split while the test runs (a heap buffer once made
    /// `madvise` fail with ENOMEM on CI, with the test harness's other threads allocating).
    struct SharedMapping {
        ptr: *mut u8,
        len: usize,
    }

    impl SharedMapping {
        fn new(len: usize) -> Self {
            // SAFETY: plain syscalls on a file descriptor this function owns; every result is
            // checked before use and the descriptor is closed once mapped.
            unsafe {
                let fd = libc::memfd_create(c"rcmot-prefault-test".as_ptr(), libc::MFD_CLOEXEC);
                assert!(fd >= 0, "memfd_create: {}", std::io::Error::last_os_error());
                assert_eq!(libc::ftruncate(fd, len as libc::off_t), 0);
                let ptr = libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    fd,
                    0,
                );
                libc::close(fd);
                assert_ne!(
                    ptr,
                    libc::MAP_FAILED,
                    "mmap: {}",
                    std::io::Error::last_os_error()
                );
                Self {
                    ptr: ptr.cast(),
                    len,
                }
            }
        }

        fn bytes(&mut self) -> &mut [u8] {
            // SAFETY: [ptr, ptr + len) is mapped read-write for the life of `self`.
            unsafe { std::slice::from_raw_parts_mut(self.ptr, self.len) }
        }
    }

    impl Drop for SharedMapping {
        fn drop(&mut self) {
            // SAFETY: the mapping made in `new`, unmapped once.
            unsafe { libc::munmap(self.ptr.cast(), self.len) };
        }
    }

    #[test]
    fn populates_a_shared_mapping_without_changing_it() {
        let len = 3 << 20;
        let mut map = SharedMapping::new(len);
        let buf = map.bytes();
        buf.fill(7);
        let done = populate_mapping_of(&mut buf[4096..8192]).expect("prefault");
        assert!(done.bytes() >= 4096);
        // MADV_POPULATE_WRITE keeps contents and covers the whole region; the fallback only
        // writes inside the range.
        if let Prefault::Mapping { bytes } = done {
            assert_eq!(bytes, len);
            assert_eq!(buf[4096], 7);
        }
        assert_eq!(buf[0], 7);
        assert_eq!(buf[len - 1], 7);
    }
}
