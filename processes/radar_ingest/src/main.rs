//! `rcmot-radar-ingest`: thin process wrapper (config, tracing, iceoryx2 node, loop) around the library.

fn main() -> anyhow::Result<()> {
    anyhow::bail!("rcmot-radar-ingest: process wrapper not written yet")
}
