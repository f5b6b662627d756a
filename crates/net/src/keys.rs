//! Key expressions and the channels a bridge carries.
//!
//! Every rig's data is under `rcmot/<site>/<rig>/<channel>`, the channel being the iceoryx2
//! service name (`tracks/fusion`, `radar_detections`, ...) or `health` (the bridge's own
//! once-a-second summary). The fleet publishes under `rcmot/<site>/fleet/site/tracks`.

use shm_types::service_names as names;

/// The key-expression prefix of everything rcmot publishes.
pub const ROOT: &str = "rcmot";
/// The reserved "rig" name the fleet publishes under.
pub const FLEET: &str = "fleet";

/// What a bridge can carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// `tracks/fusion` (`Tracks`).
    TracksFusion,
    /// `tracks/radar` (`Tracks`).
    TracksRadar,
    /// `tracks/camera` (`Tracks`).
    TracksCamera,
    /// `radar_detections` (`RadarDetections`).
    RadarDetections,
    /// `camera_detections` (`CameraDetections`).
    CameraDetections,
    /// `calibration` (`Calibration`).
    Calibration,
    /// `health`: the bridge's summary (JSON, once a second): rates, drops, latency.
    Health,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 7] = [
        Channel::TracksFusion,
        Channel::TracksRadar,
        Channel::TracksCamera,
        Channel::RadarDetections,
        Channel::CameraDetections,
        Channel::Calibration,
        Channel::Health,
    ];

    /// The channel's name: the iceoryx2 service name, or `health`.
    pub fn name(self) -> &'static str {
        match self {
            Self::TracksFusion => names::TRACKS_FUSION,
            Self::TracksRadar => names::TRACKS_RADAR,
            Self::TracksCamera => names::TRACKS_CAMERA,
            Self::RadarDetections => names::RADAR_DETECTIONS,
            Self::CameraDetections => names::CAMERA_DETECTIONS,
            Self::Calibration => names::CALIBRATION,
            Self::Health => "health",
        }
    }

    /// Parses a channel name.
    pub fn parse(s: &str) -> Result<Self, KeyError> {
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| KeyError::Channel {
                name: s.to_owned(),
                known: Self::ALL.map(Channel::name).join(", "),
            })
    }
}

/// Errors of names used in key expressions.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// A site or rig name with characters outside `[A-Za-z0-9_-]`, empty or too long.
    #[error("{what} {name:?}: use 1 to 32 characters of A-Z a-z 0-9 _ -")]
    Name {
        /// `site` or `rig`.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// `fleet` is the fleet's own prefix.
    #[error("rig name {0:?} is reserved for the fleet's output")]
    Reserved(String),
    /// Unknown channel.
    #[error("unknown channel {name:?} (known: {known})")]
    Channel {
        /// The name.
        name: String,
        /// The known channels.
        known: String,
    },
}

/// Checks a site or rig name (`what` names it in the error).
pub fn validate_name(what: &'static str, name: &str) -> Result<(), KeyError> {
    let ok = !name.is_empty()
        && name.len() <= 32
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if !ok {
        return Err(KeyError::Name {
            what,
            name: name.to_owned(),
        });
    }
    if what == "rig" && name == FLEET {
        return Err(KeyError::Reserved(name.to_owned()));
    }
    Ok(())
}

/// `rcmot/<site>/<rig>/<channel>`.
pub fn rig_key(site: &str, rig: &str, channel: Channel) -> String {
    format!("{ROOT}/{site}/{rig}/{}", channel.name())
}

/// `rcmot/<site>/*/<channel>`: one channel of every rig of a site.
pub fn all_rigs_key(site: &str, channel: Channel) -> String {
    format!("{ROOT}/{site}/*/{}", channel.name())
}

/// `rcmot/<site>/fleet/site/tracks`: the site picture.
pub fn site_tracks_key(site: &str) -> String {
    format!("{ROOT}/{site}/{FLEET}/{}", names::SITE_TRACKS)
}

/// The rig name of a key `rcmot/<site>/<rig>/...` (None for another site or shape).
pub fn rig_of<'k>(key: &'k str, site: &str) -> Option<&'k str> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let rest = rest.strip_prefix(site)?.strip_prefix('/')?;
    rest.split('/').next().filter(|r| !r.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys() {
        assert_eq!(
            rig_key("s1", "north", Channel::TracksFusion),
            "rcmot/s1/north/tracks/fusion"
        );
        assert_eq!(all_rigs_key("s1", Channel::Health), "rcmot/s1/*/health");
        assert_eq!(site_tracks_key("s1"), "rcmot/s1/fleet/site/tracks");
        assert_eq!(rig_of("rcmot/s1/north/tracks/fusion", "s1"), Some("north"));
        assert_eq!(rig_of("rcmot/s2/north/tracks/fusion", "s1"), None);
        for c in Channel::ALL {
            assert_eq!(Channel::parse(c.name()), Ok(c));
        }
        assert!(
            Channel::parse("adc")
                .unwrap_err()
                .to_string()
                .contains("known:")
        );
        assert!(validate_name("rig", "north-1").is_ok());
        assert!(validate_name("rig", "a/b").is_err());
        assert!(validate_name("rig", "fleet").is_err());
        assert!(validate_name("site", "").is_err());
    }
}
