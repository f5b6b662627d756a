//! `rcmot fft`: RAD tensors of a DCA1000 capture as RADDet-style `.npy` files
//! (`<out>/RAD/<frame:06>.npy`, complex64 `<c8`, shape (R, A, D), C order), computed with the
//! same `rcmot_radar_fft::RadFft` as the `rcmot-radar-fft` process.

use std::mem::MaybeUninit;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use rcmot_radar::RadarConfig;
use rcmot_radar::dca1000::{BinReader, FrameRead};
use rcmot_radar_fft::{FftOptions, RadFft, Window};
use shm_types::{C32, CI16};

/// Arguments of `rcmot fft`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// TI mmWave CLI profile of the capture.
    #[arg(long)]
    pub cfg: PathBuf,
    /// DCA1000 raw capture (`adc.bin`).
    #[arg(long)]
    pub adc: PathBuf,
    /// Output directory (RAD/ is created inside).
    #[arg(long)]
    pub out: PathBuf,
    /// Frame range `START..END` (end exclusive; either side may be omitted).
    #[arg(long)]
    pub frames: Option<String>,
    /// Azimuth bins (zero padding of the 8-element virtual array).
    #[arg(long, default_value_t = 256)]
    pub azimuth_bins: usize,
    /// Window over the samples of a chirp.
    #[arg(long, value_enum, default_value_t = WindowArg::Hann)]
    pub range_window: WindowArg,
    /// Window over the loops of a frame.
    #[arg(long, value_enum, default_value_t = WindowArg::Hann)]
    pub doppler_window: WindowArg,
    /// Subtract the mean over loops (static clutter) before the Doppler FFT.
    #[arg(long)]
    pub clutter_removal: bool,
    /// TDM-MIMO Doppler compensation before the azimuth FFT (moving targets at their true
    /// azimuth; see `FftOptions::doppler_compensation`).
    #[arg(long)]
    pub doppler_compensation: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Window choice on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum WindowArg {
    /// Symmetric Hann (numpy.hanning).
    Hann,
    /// Rectangular.
    None,
}

impl From<WindowArg> for Window {
    fn from(w: WindowArg) -> Self {
        match w {
            WindowArg::Hann => Window::Hann,
            WindowArg::None => Window::None,
        }
    }
}

/// Parses `START..END`, `START..`, `..END` or a single frame `N`.
pub fn parse_frame_range(s: &str) -> Result<(u64, Option<u64>)> {
    let num = |t: &str, what: &str| -> Result<u64> {
        t.trim()
            .parse::<u64>()
            .with_context(|| format!("--frames {s:?}: {what} {t:?} is not a frame number"))
    };
    if let Some((a, b)) = s.split_once("..") {
        let start = if a.trim().is_empty() {
            0
        } else {
            num(a, "start")?
        };
        let end = if b.trim().is_empty() {
            None
        } else {
            Some(num(b, "end")?)
        };
        if end.is_some_and(|e| e < start) {
            bail!("--frames {s:?}: end before start");
        }
        Ok((start, end))
    } else {
        let n = num(s, "frame")?;
        Ok((n, Some(n + 1)))
    }
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let cfg = RadarConfig::from_file(&args.cfg)?;
    let opts = FftOptions {
        azimuth_bins: args.azimuth_bins,
        range_window: args.range_window.into(),
        doppler_window: args.doppler_window.into(),
        clutter_removal: args.clutter_removal,
        doppler_compensation: args.doppler_compensation,
    };
    let mut fft = RadFft::new(&cfg, opts).context("fft options")?;
    let mut reader = BinReader::open(&args.adc, cfg.adc_frame_bytes).with_context(|| {
        format!(
            "opening capture with the frame size of {}",
            args.cfg.display()
        )
    })?;
    let total = reader.complete_frames() + u64::from(reader.trailing_bytes() > 0);
    let (start, end) = match &args.frames {
        Some(r) => parse_frame_range(r)?,
        None => (0, None),
    };
    let end = end.unwrap_or(total).min(total);
    if start >= end {
        bail!(
            "{}: no frames selected ({} frames in the file, range {start}..{end})",
            args.adc.display(),
            total
        );
    }
    reader.seek_frame(start)?;
    let dir = args.out.join("RAD");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let h = fft.header_template();
    let shape = [
        h.range_bins as usize,
        h.azimuth_bins as usize,
        h.doppler_bins as usize,
    ];
    let mut adc = vec![CI16::default(); cfg.adc_frame_len()];
    let mut rad: Vec<MaybeUninit<C32>> = Vec::with_capacity(fft.output_len());
    rad.resize_with(fft.output_len(), MaybeUninit::uninit);
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(end - start)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames {per_sec} eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let t0 = std::time::Instant::now();
    for index in start..end {
        match reader.read_frame(&mut adc)? {
            FrameRead::End => break,
            FrameRead::Truncated { bytes_missing, .. } => bar.suspend(|| {
                tracing::warn!("frame {index} is truncated: {bytes_missing} bytes zero-filled");
            }),
            FrameRead::Complete { .. } => {}
        }
        fft.process(&adc, &mut rad)?;
        // SAFETY: `process` wrote every element of `rad` (it returned Ok), so all are
        // initialised; MaybeUninit<C32> has C32's layout.
        let done: &[C32] =
            unsafe { std::slice::from_raw_parts(rad.as_ptr().cast::<C32>(), rad.len()) };
        let path = dir.join(format!("{index:06}.npy"));
        rcmot_radar_fft::npy::write_c64(&path, &shape, done)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let n = end - start;
    eprintln!(
        "wrote {n} RAD tensors {:?} to {} ({:.1} frames/s)",
        shape,
        dir.display(),
        n as f64 / t0.elapsed().as_secs_f64().max(1e-9)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges() {
        assert_eq!(parse_frame_range("3..7").unwrap(), (3, Some(7)));
        assert_eq!(parse_frame_range("3..").unwrap(), (3, None));
        assert_eq!(parse_frame_range("..7").unwrap(), (0, Some(7)));
        assert_eq!(parse_frame_range("5").unwrap(), (5, Some(6)));
        assert!(parse_frame_range("7..3").is_err());
        assert!(parse_frame_range("a..3").is_err());
    }
}
