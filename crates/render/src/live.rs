//! [`LiveImages`]: the renderer for a pipeline's `sim` camera source, truth-free (images, image
//! size, frame timing and outages; no poses, intrinsics or labels).

use rcmot_sim::Scenario;
use rcmot_sim::ScenarioError;

use crate::{RenderError, RenderOptions, Renderer, Weather};

/// Live camera image generator (truth-free API over [`Renderer`]).
#[derive(Debug)]
pub struct LiveImages {
    inner: Renderer,
}

impl LiveImages {
    /// A generator for `scenario` (preset name or TOML path) with `seed` and `weather`
    /// (`None`: the scenario's default, see [`Weather::for_scenario`]).
    pub fn new(scenario: &str, seed: u64, weather: Option<Weather>) -> Result<Self, ScenarioError> {
        let s = Scenario::load(scenario)?;
        Ok(Self {
            inner: Renderer::new(
                &s,
                seed,
                RenderOptions {
                    weather,
                    noiseless: false,
                },
            ),
        })
    }

    /// Image size `(width, height)` (px).
    pub fn image_size(&self) -> (u32, u32) {
        self.inner.image_size()
    }

    /// Camera frame period (ns).
    pub fn period_ns(&self) -> u64 {
        self.inner.period_ns()
    }

    /// Time of camera frame 0 relative to radar frame 0 (ns): frame `j` is at
    /// `offset_ns() + j · period_ns()` after the scenario epoch.
    pub fn offset_ns(&self) -> i64 {
        self.inner.offset_ns()
    }

    /// The weather rendered.
    pub fn weather(&self) -> Weather {
        self.inner.weather()
    }

    /// Renders frame `index` into `out` (RGB8, `stride` bytes per row). Returns `Ok(false)`
    /// during a scenario camera outage (nothing rendered: publish nothing).
    pub fn frame(
        &mut self,
        index: u64,
        out: &mut [u8],
        stride: usize,
    ) -> Result<bool, RenderError> {
        if self.inner.in_outage(index) {
            return Ok(false);
        }
        self.inner.render(index, out, stride)?;
        Ok(true)
    }
}
