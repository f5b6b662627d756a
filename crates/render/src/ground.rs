//! The ground: a layout of axis-aligned rectangles (asphalt, lane markings, kerbs, sidewalks,
//! zebra crossings, parking bays) on grass or a parking lot, chosen by the scenario's name.
//! Coordinates are world metres (x right, y forward of the radar at yaw 0).

/// What a rectangle of ground is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// Road surface.
    Asphalt,
    /// A painted line (`dash_m` > 0: dashes of that length along the line, gaps as long).
    Marking {
        /// The line runs along x (true) or along y.
        along_x: bool,
        /// Dash length (m); 0 = solid.
        dash_m: f32,
        /// Yellow (true) or white paint.
        yellow: bool,
    },
    /// Zebra crossing: white bars 0.5 m wide, 0.5 m apart, parallel to the traffic.
    Zebra {
        /// The road the crossing spans runs along x (true) or along y.
        road_along_x: bool,
    },
    /// Raised kerb stone.
    Kerb,
    /// Paved sidewalk.
    Sidewalk,
    /// Parking bays: white lines across x every `pitch_m` metres.
    Bays {
        /// Bay width (m).
        pitch_m: f32,
    },
}

/// One rectangle `[x0, x1) × [y0, y1)` of a [`Surface`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Patch {
    /// x range (m).
    pub x: [f32; 2],
    /// y range (m).
    pub y: [f32; 2],
    /// What it is.
    pub surface: Surface,
}

/// What lies where no patch does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Base {
    /// Grass.
    Grass,
    /// An asphalt parking lot.
    Lot,
}

/// The ground layout of a scenario; the first patch that holds a point wins.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Patches, highest priority first.
    pub patches: Vec<Patch>,
    /// Everywhere else.
    pub base: Base,
}

const fn patch(x0: f32, x1: f32, y0: f32, y1: f32, surface: Surface) -> Patch {
    Patch {
        x: [x0, x1],
        y: [y0, y1],
        surface,
    }
}

const FAR: f32 = 1.0e4;

impl Layout {
    /// The layout of the preset `name` (scenarios derived from a preset keep its layout: the
    /// controlled and failure presets are a parking lot, `campus-street` a two-lane street,
    /// `urban-intersection` a crossing of two streets); anything else is grass.
    pub fn for_scenario(name: &str) -> Self {
        use Surface::*;
        match name {
            "campus-street" => Self {
                patches: vec![
                    patch(1.0, 3.0, 13.0, 20.5, Zebra { road_along_x: true }),
                    patch(
                        -FAR,
                        FAR,
                        16.67,
                        16.83,
                        Marking {
                            along_x: true,
                            dash_m: 3.0,
                            yellow: false,
                        },
                    ),
                    patch(
                        -FAR,
                        FAR,
                        13.2,
                        13.3,
                        Marking {
                            along_x: true,
                            dash_m: 0.0,
                            yellow: false,
                        },
                    ),
                    patch(
                        -FAR,
                        FAR,
                        20.2,
                        20.3,
                        Marking {
                            along_x: true,
                            dash_m: 0.0,
                            yellow: false,
                        },
                    ),
                    patch(-FAR, FAR, 13.0, 20.5, Asphalt),
                    patch(-FAR, FAR, 12.8, 13.0, Kerb),
                    patch(-FAR, FAR, 20.5, 20.7, Kerb),
                    patch(-FAR, FAR, 9.6, 12.8, Sidewalk),
                    patch(-FAR, FAR, 20.7, 23.8, Sidewalk),
                ],
                base: Base::Grass,
            },
            "urban-intersection" => Self {
                patches: vec![
                    patch(
                        -4.2,
                        4.2,
                        24.4,
                        27.0,
                        Zebra {
                            road_along_x: false,
                        },
                    ),
                    patch(-8.0, 8.0, 13.6, 15.6, Zebra { road_along_x: true }),
                    patch(
                        -FAR,
                        -4.2,
                        19.88,
                        20.12,
                        Marking {
                            along_x: true,
                            dash_m: 0.0,
                            yellow: true,
                        },
                    ),
                    patch(
                        4.2,
                        FAR,
                        19.88,
                        20.12,
                        Marking {
                            along_x: true,
                            dash_m: 0.0,
                            yellow: true,
                        },
                    ),
                    patch(
                        -0.1,
                        0.1,
                        27.0,
                        FAR,
                        Marking {
                            along_x: false,
                            dash_m: 0.0,
                            yellow: true,
                        },
                    ),
                    patch(
                        -FAR,
                        FAR,
                        17.9,
                        18.02,
                        Marking {
                            along_x: true,
                            dash_m: 3.0,
                            yellow: false,
                        },
                    ),
                    patch(
                        -FAR,
                        FAR,
                        21.98,
                        22.1,
                        Marking {
                            along_x: true,
                            dash_m: 3.0,
                            yellow: false,
                        },
                    ),
                    patch(-FAR, FAR, 15.8, 24.4, Asphalt),
                    patch(-4.2, 4.2, 24.4, FAR, Asphalt),
                    patch(-FAR, FAR, 15.6, 15.8, Kerb),
                    patch(-4.4, -4.2, 24.6, FAR, Kerb),
                    patch(4.2, 4.4, 24.6, FAR, Kerb),
                    patch(-FAR, -4.2, 24.4, 24.6, Kerb),
                    patch(4.2, FAR, 24.4, 24.6, Kerb),
                    patch(-FAR, FAR, 13.0, 15.6, Sidewalk),
                    patch(-7.5, -4.4, 24.6, FAR, Sidewalk),
                    patch(4.4, 7.5, 24.6, FAR, Sidewalk),
                    patch(-FAR, -4.4, 24.6, 27.5, Sidewalk),
                    patch(4.4, FAR, 24.6, 27.5, Sidewalk),
                ],
                base: Base::Grass,
            },
            n if n.starts_with("controlled") || n.ends_with("failure") || n == "decalibration" => {
                Self {
                    patches: vec![
                        patch(-FAR, FAR, 26.0, 31.0, Bays { pitch_m: 2.6 }),
                        patch(
                            -FAR,
                            FAR,
                            25.9,
                            26.0,
                            Marking {
                                along_x: true,
                                dash_m: 0.0,
                                yellow: false,
                            },
                        ),
                    ],
                    base: Base::Lot,
                }
            }
            _ => Self {
                patches: Vec::new(),
                base: Base::Grass,
            },
        }
    }

    /// Albedo (linear 0–255 RGB) of the ground at `(x, y)`, with a texture value `tex` in
    /// [-1, 1] from the caller's noise.
    #[inline]
    pub fn albedo(&self, x: f32, y: f32, tex: f32) -> [f32; 3] {
        for p in &self.patches {
            if x >= p.x[0] && x < p.x[1] && y >= p.y[0] && y < p.y[1] {
                return surface_albedo(p.surface, x, y, tex);
            }
        }
        match self.base {
            Base::Grass => {
                let g = 1.0 + 0.18 * tex;
                [62.0 * g, 104.0 * g, 46.0 * g]
            }
            Base::Lot => asphalt(tex),
        }
    }
}

/// `floor(x)` without a libm call (baseline x86-64 has no rounding instruction; the ground is
/// evaluated per pixel). Exact for |x| < 2²³.
#[inline]
pub(crate) fn fast_floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    if t > x { t - 1.0 } else { t }
}

/// `fmod(x, m)` for `m > 0` without a libm `fmod` call.
#[inline]
fn fmod(x: f32, m: f32) -> f32 {
    x - m * fast_floor(x / m)
}

#[inline]
fn asphalt(tex: f32) -> [f32; 3] {
    let g = 88.0 * (1.0 + 0.12 * tex);
    [g, g, g * 1.04]
}

#[inline]
fn surface_albedo(s: Surface, x: f32, y: f32, tex: f32) -> [f32; 3] {
    const WHITE: [f32; 3] = [215.0, 215.0, 205.0];
    match s {
        Surface::Asphalt => asphalt(tex),
        Surface::Marking {
            along_x,
            dash_m,
            yellow,
        } => {
            let along = if along_x { x } else { y };
            if dash_m > 0.0 && fmod(along / dash_m, 2.0) >= 1.0 {
                asphalt(tex)
            } else if yellow {
                [210.0, 170.0, 40.0]
            } else {
                WHITE
            }
        }
        Surface::Zebra { road_along_x } => {
            let across = if road_along_x { y } else { x };
            if fmod(across, 1.0) < 0.5 {
                WHITE
            } else {
                asphalt(tex)
            }
        }
        Surface::Kerb => [160.0, 158.0, 150.0],
        Surface::Sidewalk => {
            // 0.5 m paving slabs with darker joints.
            let joint = fmod(x, 0.5) < 0.03 || fmod(y, 0.5) < 0.03;
            let g = if joint {
                105.0
            } else {
                140.0 * (1.0 + 0.06 * tex)
            };
            [g * 1.02, g, g * 0.96]
        }
        Surface::Bays { pitch_m } => {
            if fmod(x, pitch_m) < 0.1 {
                WHITE
            } else {
                asphalt(tex)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn street_has_markings_and_kerbs() {
        let l = Layout::for_scenario("campus-street");
        assert_eq!(l.albedo(-4.0, 16.75, 0.0), [215.0, 215.0, 205.0]); // dash at x -6..-3
        assert_eq!(l.albedo(-2.0, 16.75, 0.0), asphalt(0.0)); // gap at x -3..0
        assert_eq!(l.albedo(10.0, 12.9, 0.0), [160.0, 158.0, 150.0]);
        assert_eq!(l.albedo(10.0, 40.0, 0.0)[1], 104.0); // grass beyond
        let lot = Layout::for_scenario("controlled-2");
        assert_eq!(lot.base, Base::Lot);
    }
}
