//! `rcmot-radar-detect`: thin process wrapper (config, tracing, iceoryx2 node, loop) around the library.

fn main() -> anyhow::Result<()> {
    anyhow::bail!("rcmot-radar-detect: process wrapper not written yet")
}
