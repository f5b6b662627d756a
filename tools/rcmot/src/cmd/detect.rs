//! `rcmot detect`: radar detection on a recording, one CSV row per detection, through the
//! offline pipeline's radar chain (`rcmot_offline::radar`: the live file source, FFT with the
//! fused RA power map, `detect_with_power`). The CSV format is documented in docs/detection.md.

use anyhow::{Context, Result};
use rcmot_offline::{CSV_HEADER, detect_recording, write_csv_rows};
use rcmot_radar_detect::DetectorConfig;
use rcmot_radar_fft::FftOptions;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `rcmot detect`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording directory (radar.cfg, adc.bin, meta.json).
    #[arg(long)]
    pub recording: PathBuf,
    /// Output CSV (`frame,t_ns,range_m,azimuth_rad,x,y,velocity_mps,snr_db,...`).
    #[arg(long)]
    pub out: PathBuf,
    /// Detector TOML (backend, [cfar], [grouping], [yolo]); default: built-in CFAR settings.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Frames `A..B` (half-open); default: all.
    #[arg(long)]
    pub frames: Option<String>,
}

/// Parses `A..B`, `A..` or `A`.
pub fn parse_frames(s: &str) -> Result<(u64, u64)> {
    let s = s.trim();
    let (a, b) = match s.split_once("..") {
        Some((a, b)) => (a, b),
        None => (s, ""),
    };
    let a: u64 = if a.is_empty() {
        0
    } else {
        a.parse()
            .with_context(|| format!("--frames `{s}`: start `{a}`"))?
    };
    let b: u64 = if b.is_empty() {
        if s.contains("..") { u64::MAX } else { a + 1 }
    } else {
        b.parse()
            .with_context(|| format!("--frames `{s}`: end `{b}`"))?
    };
    anyhow::ensure!(b > a, "--frames `{s}`: empty range");
    Ok((a, b))
}

/// Loads the detector config (default when `None`).
pub fn load_config(p: Option<&PathBuf>) -> Result<DetectorConfig> {
    Ok(match p {
        Some(p) => DetectorConfig::from_file(p)
            .with_context(|| format!("loading detector config {}", p.display()))?,
        None => DetectorConfig::default(),
    })
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let cfg = load_config(args.config.as_ref())?;
    let range = args.frames.as_deref().map(parse_frames).transpose()?;
    let mut text = String::with_capacity(1 << 20);
    text.push_str(CSV_HEADER);
    text.push('\n');
    let (mut rows, mut overflow) = (0u64, 0u64);
    let started = std::time::Instant::now();
    let n = detect_recording(&args.recording, &cfg, FftOptions::default(), range, |f| {
        write_csv_rows(f.index, f.t_ns, f.detections, &mut text);
        rows += f.detections.count as u64;
        overflow += f.detections.overflow as u64;
        true
    })
    .with_context(|| format!("detecting on recording {}", args.recording.display()))?;
    let mut file = std::fs::File::create(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    file.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "{n} frames, {rows} detections ({overflow} over capacity) in {:.2} s -> {}",
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_frames;

    #[test]
    fn frame_ranges() {
        assert_eq!(parse_frames("3..7").unwrap(), (3, 7));
        assert_eq!(parse_frames("5").unwrap(), (5, 6));
        assert_eq!(parse_frames("5..").unwrap(), (5, u64::MAX));
        assert!(parse_frames("7..3").is_err());
        assert!(parse_frames("x..3").is_err());
    }
}
