//! Deterministic random streams: one generator per (seed, stream, frame index), so a frame's
//! random draws do not depend on which frames were generated before it (the live generators and
//! `rcmot sim` produce identical data for a seed).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Independent random streams of the simulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Radar thermal noise and scintillation of frame k.
    Radar = 1,
    /// Camera detector errors of camera frame k.
    Camera = 2,
    /// Scene set-up (random clutter, per-scatterer phases); index 0.
    Scene = 3,
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Mixes a seed with a stream and an index into one 64-bit value.
pub fn mix(seed: u64, stream: u64, index: u64) -> u64 {
    splitmix64(splitmix64(splitmix64(seed) ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93)) ^ index)
}

/// The generator of `stream` at `index` for `seed`.
pub fn frame_rng(seed: u64, stream: Stream, index: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(seed, stream as u64, index))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = frame_rng(7, Stream::Radar, 3).random();
        let b: u64 = frame_rng(7, Stream::Radar, 3).random();
        let c: u64 = frame_rng(7, Stream::Radar, 4).random();
        let d: u64 = frame_rng(7, Stream::Camera, 3).random();
        let e: u64 = frame_rng(8, Stream::Radar, 3).random();
        assert_eq!(a, b);
        assert!(a != c && a != d && a != e);
    }
}
