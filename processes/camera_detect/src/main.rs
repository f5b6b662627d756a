//! `rcmot-camera-detect`: thin process wrapper (config, tracing, iceoryx2 node, loop) around the library.

fn main() -> anyhow::Result<()> {
    anyhow::bail!("rcmot-camera-detect: process wrapper not written yet")
}
