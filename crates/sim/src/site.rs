//! Multi-rig sites: one world seen by several radar+camera rigs (issue 19).
//!
//! A site file names a world scenario (objects in the site frame; its radar section is unused)
//! and the rigs' poses in that frame. [`write_site_recording`] writes one ordinary recording per
//! rig (`<out>/<rig>/`: the world seen from that rig's radar, its `gt.csv` in the rig frame) and
//! the site ground truth `<out>/site_gt.csv` (site frame; every object inside at least one
//! written rig's field of view), plus `<out>/site.toml` (the resolved site file, rig subset
//! included). Rig `i` (its index in the site file) records with seed
//! `world seed + 1000·(i + 1)`, so rigs see independent noise and detector errors.
//!
//! ```no_run
//! use rcmot_sim::site::{Site, write_site_recording};
//! let site = Site::load("site-intersection").unwrap();
//! let summary = write_site_recording(&site, &["w", "e"], "rec/site".as_ref(), Some(10.0), None).unwrap();
//! assert_eq!(summary.rigs.len(), 2);
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::record::{RecordError, RecordOptions, RecordSummary, write_recording};
use crate::scenario::{Scenario, ScenarioError};
use crate::world::World;
use rcmot_recording::GtRow;

/// The site presets shipped under `scenarios/`, embedded: `(name, TOML text)`.
pub const SITE_PRESETS: &[(&str, &str)] = &[(
    "site-intersection",
    include_str!("../../../scenarios/site-intersection.site.toml"),
)];

/// The world scenarios the site presets name, embedded.
const WORLDS: &[(&str, &str)] = &[(
    "site-intersection-world",
    include_str!("../../../scenarios/site-intersection-world.toml"),
)];

/// One rig of a site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteRig {
    /// Rig name (`[A-Za-z0-9_-]`, also its recording directory).
    pub name: String,
    /// Radar position, site x (m).
    pub x_m: f64,
    /// Radar position, site y (m).
    pub y_m: f64,
    /// Boresight yaw from site +y towards +x (degrees).
    pub yaw_deg: f64,
}

/// A site file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Site {
    /// Short name.
    #[serde(default)]
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// World scenario: a preset name, or a path relative to the site file.
    pub world: String,
    /// The rigs.
    pub rigs: Vec<SiteRig>,
    /// Directory relative paths resolve against.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

/// Errors of loading a site or writing its recordings.
#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    /// The site file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// TOML syntax or schema error.
    #[error("{origin}: {message}")]
    Toml {
        /// File or preset.
        origin: String,
        /// Parser message (line and column).
        message: String,
    },
    /// A value that makes no sense.
    #[error("{origin}: {field}: {message}")]
    Invalid {
        /// File or preset.
        origin: String,
        /// Field.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The world scenario.
    #[error("world of site {site}: {source}")]
    World {
        /// Site.
        site: String,
        /// Cause.
        source: ScenarioError,
    },
    /// Writing a rig's recording.
    #[error("rig {rig}: {source}")]
    Record {
        /// Rig.
        rig: String,
        /// Cause.
        source: RecordError,
    },
    /// Writing the site files.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// What [`write_site_recording`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SiteSummary {
    /// Per rig: name and its recording's summary.
    pub rigs: Vec<(String, RecordSummary)>,
    /// Rows of `site_gt.csv`.
    pub site_gt_rows: u64,
}

impl Site {
    /// Parses a site file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, SiteError> {
        let s: Site = toml::from_str(text).map_err(|e| SiteError::Toml {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        s.validate(origin)?;
        Ok(s)
    }

    /// Loads a site preset by name ([`SITE_PRESETS`]) or a site file by path.
    pub fn load(name_or_path: &str) -> Result<Self, SiteError> {
        if let Some((name, text)) = SITE_PRESETS.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(text, &format!("site preset {name}"));
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|source| SiteError::Io {
            path: name_or_path.to_owned(),
            source,
        })?;
        let mut s = Self::parse(&text, name_or_path)?;
        s.base_dir = Path::new(name_or_path).parent().map(Path::to_path_buf);
        Ok(s)
    }

    fn validate(&self, origin: &str) -> Result<(), SiteError> {
        let bad = |field: String, message: String| SiteError::Invalid {
            origin: origin.to_owned(),
            field,
            message,
        };
        if self.rigs.is_empty() || self.rigs.len() > 32 {
            return Err(bad(
                "rigs".into(),
                format!("1 to 32 rigs, got {}", self.rigs.len()),
            ));
        }
        for (i, r) in self.rigs.iter().enumerate() {
            let ok = !r.name.is_empty()
                && r.name.len() <= 32
                && r.name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
            if !ok {
                return Err(bad(
                    format!("rigs[{i}].name"),
                    format!("{:?}: use A-Z a-z 0-9 _ -", r.name),
                ));
            }
            if self.rigs[..i].iter().any(|o| o.name == r.name) {
                return Err(bad(
                    format!("rigs[{i}].name"),
                    format!("{:?} twice", r.name),
                ));
            }
            for (f, v) in [("x_m", r.x_m), ("y_m", r.y_m), ("yaw_deg", r.yaw_deg)] {
                if !v.is_finite() || v.abs() > 1e5 {
                    return Err(bad(
                        format!("rigs[{i}].{f}"),
                        format!("must be finite and within ±1e5, got {v}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The world scenario.
    pub fn world(&self) -> Result<Scenario, SiteError> {
        let world = |source| SiteError::World {
            site: self.name.clone(),
            source,
        };
        if let Some((name, text)) = WORLDS.iter().find(|(n, _)| *n == self.world) {
            return Scenario::parse(text, name).map_err(world);
        }
        let path = match &self.base_dir {
            Some(d) if Path::new(&self.world).is_relative() => d.join(&self.world),
            _ => PathBuf::from(&self.world),
        };
        Scenario::load(&path.display().to_string()).map_err(world)
    }

    /// The world as seen by rig `i`: the world scenario with that rig's radar pose.
    pub fn rig_scenario(&self, world: &Scenario, i: usize) -> Scenario {
        let r = &self.rigs[i];
        let mut s = world.clone();
        s.radar.x_m = r.x_m;
        s.radar.y_m = r.y_m;
        s.radar.yaw_deg = r.yaw_deg;
        s.seed = world.seed + 1000 * (i as u64 + 1);
        s.name = format!("{}/{}", self.name, r.name);
        s
    }
}

/// Writes one recording per rig named in `rigs` (all rigs when empty) under `out/<rig>/`, and
/// the site ground truth and site file (see the module docs).
pub fn write_site_recording(
    site: &Site,
    rigs: &[&str],
    out: &Path,
    seconds: Option<f64>,
    seed: Option<u64>,
) -> Result<SiteSummary, SiteError> {
    let mut world = site.world()?;
    if let Some(s) = seed {
        world.seed = s;
    }
    let chosen: Vec<usize> = if rigs.is_empty() {
        (0..site.rigs.len()).collect()
    } else {
        let mut v = Vec::new();
        for name in rigs {
            let Some(i) = site.rigs.iter().position(|r| r.name == *name) else {
                return Err(SiteError::Invalid {
                    origin: site.name.clone(),
                    field: "rigs".into(),
                    message: format!(
                        "no rig {name:?} (rigs: {})",
                        site.rigs
                            .iter()
                            .map(|r| r.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                });
            };
            v.push(i);
        }
        v
    };
    let mut summary = SiteSummary::default();
    let mut period_ns = 0;
    let mut frames = 0;
    let mut scenarios = Vec::new();
    for &i in &chosen {
        let s = site.rig_scenario(&world, i);
        let name = site.rigs[i].name.clone();
        let opts = RecordOptions {
            seconds,
            seed: None,
        };
        let r = write_recording(&s, &out.join(&name), &opts, &mut |_, _| {}).map_err(|source| {
            SiteError::Record {
                rig: name.clone(),
                source,
            }
        })?;
        let meta = rcmot_recording::read_meta(&out.join(&name).join("meta.json")).map_err(|e| {
            SiteError::Write {
                path: out.join(&name),
                message: e.to_string(),
            }
        })?;
        period_ns = meta.radar_period_ns;
        frames = r.radar_frames;
        summary.rigs.push((name, r));
        scenarios.push(s);
    }
    // Site ground truth: every object inside at least one written rig's view, per radar frame.
    let mut w = world.clone();
    if let Some(sec) = seconds {
        w.duration_s = sec;
    }
    let world_model = World::new(&w);
    let views: Vec<(crate::scene::RadarPose, f64, f64)> = scenarios
        .iter()
        .map(|s| {
            let max_range = s.radar_config().map(|c| c.max_range_m).unwrap_or(50.0);
            (
                crate::scene::RadarPose::new(s),
                s.radar.fov_deg.to_radians(),
                max_range,
            )
        })
        .collect();
    let mut states = Vec::new();
    let mut rows = Vec::new();
    for k in 0..frames {
        let t_ns = k * period_ns;
        world_model.states_at(t_ns as f64 * 1e-9, &mut states);
        for st in &states {
            let seen = views.iter().any(|(pose, fov, range)| {
                let [x, y] = pose.radar_from_world(st.x_m, st.y_m);
                y > 0.0 && x.atan2(y).abs() <= *fov && x.hypot(y) < *range
            });
            if !seen {
                continue;
            }
            rows.push(GtRow {
                frame: k,
                t_ns,
                id: u64::from(st.id),
                class: st.class.object_class(),
                x: st.x_m as f32,
                y: st.y_m as f32,
                vx: st.vx_mps as f32,
                vy: st.vy_mps as f32,
            });
        }
    }
    let gt_path = out.join("site_gt.csv");
    rcmot_recording::write_gt_csv(&gt_path, &rows).map_err(|e| SiteError::Write {
        path: gt_path.clone(),
        message: e.to_string(),
    })?;
    summary.site_gt_rows = rows.len() as u64;
    let mut resolved = site.clone();
    resolved.rigs = chosen.iter().map(|&i| site.rigs[i].clone()).collect();
    let text = toml::to_string(&resolved).map_err(|e| SiteError::Write {
        path: out.join("site.toml"),
        message: e.to_string(),
    })?;
    std::fs::write(out.join("site.toml"), text).map_err(|e| SiteError::Write {
        path: out.join("site.toml"),
        message: e.to_string(),
    })?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_rigs_look_at_the_intersection() {
        for (name, text) in SITE_PRESETS {
            let s = Site::parse(text, name).unwrap();
            let w = s.world().unwrap();
            for i in 0..s.rigs.len() {
                let rs = s.rig_scenario(&w, i);
                let pose = crate::scene::RadarPose::new(&rs);
                let [x, y] = pose.radar_from_world(0.0, 0.0);
                assert!(
                    y > 20.0 && x.abs() < 10.0,
                    "rig {i} sees the centre ahead: {x} {y}"
                );
            }
        }
    }

    #[test]
    fn bad_site_files_name_the_field() {
        let e = Site::parse(
            "world = \"x\"\n[[rigs]]\nname = \"a b\"\nx_m = 0.0\ny_m = 0.0\nyaw_deg = 0.0\n",
            "s.toml",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml: rigs[0].name: \"a b\": use A-Z a-z 0-9 _ -"
        );
        let e = Site::parse(
            "world = \"x\"\n[[rigs]]\nname = \"a\"\nx_m = 0.0\n",
            "s.toml",
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("s.toml:"), "{e}");
        let e = Site::parse("world = \"x\"\nrigs = []\n", "s.toml").unwrap_err();
        assert!(e.to_string().contains("rigs: 1 to 32"), "{e}");
    }

    #[test]
    fn site_recording_of_two_rigs() {
        let dir = tempfile::tempdir().unwrap();
        let site = Site::load("site-intersection").unwrap();
        let s = write_site_recording(&site, &["w", "e"], dir.path(), Some(1.0), None).unwrap();
        assert_eq!(s.rigs.len(), 2);
        assert!(s.site_gt_rows > 0);
        for r in ["w", "e"] {
            assert!(dir.path().join(r).join("adc.bin").exists());
        }
        let gt = rcmot_recording::read_gt_csv(&dir.path().join("site_gt.csv")).unwrap();
        // The rig's gt.csv, placed in the site frame, is the site truth of the rig's view.
        let w_gt = rcmot_recording::read_gt_csv(&dir.path().join("w").join("gt.csv")).unwrap();
        let pose = site.rig_scenario(&site.world().unwrap(), 0);
        let pose = crate::scene::RadarPose::new(&pose);
        for row in w_gt.iter().filter(|r| r.frame == 10) {
            let [dx, dy] = pose.world_vec_from_radar(f64::from(row.x), f64::from(row.y));
            let site_row = gt.iter().find(|g| g.frame == 10 && g.id == row.id).unwrap();
            assert!((pose.x_m + dx - f64::from(site_row.x)).abs() < 1e-3);
            assert!((pose.y_m + dy - f64::from(site_row.y)).abs() < 1e-3);
        }
        let e = write_site_recording(&site, &["q"], dir.path(), Some(1.0), None).unwrap_err();
        assert!(e.to_string().contains("no rig \"q\""), "{e}");
    }
}
