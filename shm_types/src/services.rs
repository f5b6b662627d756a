//! Service names and sizing.
//!
//! Every iceoryx2 service of the pipeline is named here and sized explicitly: iceoryx2's defaults
//! preallocate ~34 samples per publisher, ≈1.1 GiB of `/dev/shm` for one 32 MiB tensor service.
//! A full service name is `rcmot/<namespace>/<name>`; the namespace isolates concurrent runs and
//! tests (default [`service_names::DEFAULT_NAMESPACE`]).

/// Service name constants (the part after `rcmot/<namespace>/`).
pub mod service_names {
    /// Namespace used when none is given.
    pub const DEFAULT_NAMESPACE: &str = "default";
    /// Raw ADC frames (`[CI16]` + `AdcHeader`), pub/sub and event.
    pub const ADC: &str = "adc";
    /// RAD cubes (`[C32]` + `RadCubeHeader`), pub/sub and event.
    pub const RAD: &str = "rad";
    /// RA power maps `Σ_d |RAD[r,a,d]|²` (`[f32]` of length R·A, row-major, + the
    /// `RadCubeHeader` of the cube they summarise), computed by `radar_fft` while each cell's
    /// Doppler spectrum is in cache and published just before that cube (same `frame.seq`), so
    /// the detector never re-reads the 32 MiB cube for it. Additive: RAD is unchanged.
    pub const RA_POWER: &str = "ra_power";
    /// Radar detections (`RadarDetections`), pub/sub and event.
    pub const RADAR_DETECTIONS: &str = "radar_detections";
    /// Camera detections (`CameraDetections`), pub/sub and event.
    pub const CAMERA_DETECTIONS: &str = "camera_detections";
    /// Calibration (`Calibration`), pub/sub with history and event.
    pub const CALIBRATION: &str = "calibration";
    /// Fusion tracks (`Tracks`), the main output.
    pub const TRACKS_FUSION: &str = "tracks/fusion";
    /// Radar-only tracks (`Tracks`).
    pub const TRACKS_RADAR: &str = "tracks/radar";
    /// Camera-only tracks (`Tracks`).
    pub const TRACKS_CAMERA: &str = "tracks/camera";
    /// Telemetry to the supervisor (`[u8]` + `TelemetryHeader`).
    pub const TELEMETRY: &str = "telemetry";
    /// Lockstep runs only: the last stages (calibrate, track) acknowledge every consumed
    /// radar/camera frame (`FrameHeader` of the input, stamped by the consumer).
    pub const LOCKSTEP_ACK: &str = "lockstep/ack";
    /// Lockstep runs only: each source announces its next frame (`FrameHeader`: `seq` = 1 + last
    /// published seq, `t_capture_ns` = next sensor time, `u64::MAX` at the end).
    pub const LOCKSTEP_TURN: &str = "lockstep/turn";

    /// Camera frames (`[u8]` + `CameraFrameHeader`), pub/sub and event; the slice length is
    /// the pipeline's maximum frame size.
    pub const CAMERA_FRAMES: &str = "camera_frames";

    /// The site picture of `rcmot-fleet` (`SiteTracks`), on the server. Not part of a rig
    /// pipeline (not in [`ALL`]).
    pub const SITE_TRACKS: &str = "site/tracks";

    /// Every service name, for cleanup and listing.
    pub const ALL: [&str; 11] = [
        ADC,
        RAD,
        RADAR_DETECTIONS,
        CAMERA_DETECTIONS,
        CALIBRATION,
        TRACKS_FUSION,
        TRACKS_RADAR,
        TRACKS_CAMERA,
        TELEMETRY,
        // Appended last so the event ids (index in this list) of the older services stay put.
        RA_POWER,
        CAMERA_FRAMES,
    ];

    /// The full iceoryx2 service name `rcmot/<namespace>/<name>`.
    pub fn full(namespace: &str, name: &str) -> String {
        format!("rcmot/{namespace}/{name}")
    }
}

/// Explicit sizing of a pub/sub service (see the module docs for why it matters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSizing {
    /// Publishers allowed on the service.
    pub max_publishers: usize,
    /// Subscribers allowed on the service.
    pub max_subscribers: usize,
    /// Samples a subscriber's queue holds before safe overflow drops the oldest.
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Samples delivered to a late-joining subscriber.
    pub history_size: usize,
    /// Samples a publisher may have loaned at once.
    pub max_loaned_samples: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
}

impl ServiceSizing {
    /// Raw ADC frames (768 KiB each): FFT plus one spare subscriber (recorder, tests).
    pub const ADC: Self = Self {
        max_publishers: 1,
        max_subscribers: 2,
        subscriber_max_buffer_size: 2,
        subscriber_max_borrowed_samples: 1,
        history_size: 0,
        max_loaned_samples: 1,
        max_nodes: 4,
    };
    /// RAD cubes (32 MiB each): detector plus one spare subscriber; 5 samples ≈ 160 MiB.
    pub const RAD: Self = Self {
        max_publishers: 1,
        max_subscribers: 2,
        subscriber_max_buffer_size: 1,
        subscriber_max_borrowed_samples: 1,
        history_size: 0,
        max_loaned_samples: 1,
        max_nodes: 4,
    };
    /// RA power maps (256 KiB for 256×256): the detector plus one spare subscriber; a queue of 2
    /// so the map of the cube being received is still there when the detector falls one
    /// frame behind (the RAD queue keeps only the newest cube).
    pub const RA_POWER: Self = Self {
        max_publishers: 1,
        max_subscribers: 2,
        subscriber_max_buffer_size: 2,
        subscriber_max_borrowed_samples: 1,
        history_size: 0,
        max_loaned_samples: 1,
        max_nodes: 4,
    };
    /// Detection lists (~36 KiB): calibrate, track, and spares.
    pub const DETECTIONS: Self = Self {
        max_publishers: 1,
        max_subscribers: 4,
        subscriber_max_buffer_size: 8,
        subscriber_max_borrowed_samples: 2,
        history_size: 0,
        max_loaned_samples: 2,
        max_nodes: 8,
    };
    /// Calibration: history 1 so late subscribers get the current estimate at once.
    pub const CALIBRATION: Self = Self {
        max_publishers: 1,
        max_subscribers: 4,
        subscriber_max_buffer_size: 2,
        subscriber_max_borrowed_samples: 1,
        history_size: 1,
        max_loaned_samples: 1,
        max_nodes: 8,
    };
    /// Track lists (~2.6 KiB): supervisor, recorders, user consumers.
    pub const TRACKS: Self = Self {
        max_publishers: 1,
        max_subscribers: 4,
        subscriber_max_buffer_size: 8,
        subscriber_max_borrowed_samples: 2,
        history_size: 0,
        max_loaned_samples: 2,
        max_nodes: 8,
    };
    /// Camera frames (up to [`crate::DEFAULT_MAX_FRAME_BYTES`] each unless the pipeline says):
    /// the detector, the recorder and the viewer; `3 × (1 + 1) + 1 = 7` samples (18 MiB at
    /// 1280×720 RGB). A consumer that falls behind sees the newest frame (safe overflow), never
    /// back-pressures the camera.
    pub const CAMERA_FRAMES: Self = Self {
        max_publishers: 1,
        max_subscribers: 3,
        subscriber_max_buffer_size: 1,
        subscriber_max_borrowed_samples: 1,
        history_size: 0,
        max_loaned_samples: 1,
        max_nodes: 6,
    };
    /// Telemetry: every process publishes (~2 Hz), the supervisor subscribes and drains at
    /// 50 Hz. Each publisher preallocates `2 × (4 + 2) + 1 = 13` samples of
    /// `TELEMETRY_MAX_BYTES` (3.3 MiB); a buffer of 32 made that 17 MiB per process, ~100 MiB of
    /// /dev/shm for the six processes.
    pub const TELEMETRY: Self = Self {
        max_publishers: 16,
        max_subscribers: 2,
        subscriber_max_buffer_size: 4,
        subscriber_max_borrowed_samples: 2,
        history_size: 0,
        max_loaned_samples: 1,
        max_nodes: 20,
    };

    /// Site tracks (~10 KiB): viewers, recorders, user consumers on the server.
    pub const SITE_TRACKS: Self = Self::TRACKS;

    /// Samples preallocated per publisher:
    /// `max_subscribers × (buffer + borrowed) + history + loaned`.
    pub const fn samples_per_publisher(&self) -> usize {
        self.max_subscribers
            * (self.subscriber_max_buffer_size + self.subscriber_max_borrowed_samples)
            + self.history_size
            + self.max_loaned_samples
    }

    /// The sizing a pipeline uses for the named service (see [`service_names`]).
    pub fn for_service(name: &str) -> Self {
        use service_names as n;
        match name {
            n::ADC => Self::ADC,
            n::RAD => Self::RAD,
            n::RA_POWER => Self::RA_POWER,
            n::RADAR_DETECTIONS | n::CAMERA_DETECTIONS => Self::DETECTIONS,
            n::CALIBRATION => Self::CALIBRATION,
            n::TELEMETRY => Self::TELEMETRY,
            n::CAMERA_FRAMES => Self::CAMERA_FRAMES,
            _ => Self::TRACKS,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_pipeline_fits_the_shm_budget() {
        let rad = 256 * 256 * 64 * 8;
        let adc = 192 * 4 * 256 * 4;
        let ra_power = 256 * 256 * 4;
        let total = ServiceSizing::RAD.samples_per_publisher() * rad
            + ServiceSizing::ADC.samples_per_publisher() * adc
            + ServiceSizing::RA_POWER.samples_per_publisher() * ra_power;
        assert_eq!(ServiceSizing::RAD.samples_per_publisher(), 5);
        assert!(total < 200 * 1024 * 1024, "{total}");
        // Plus one telemetry publisher per process (6) and the rest: under the 256 MiB budget.
        let telemetry =
            6 * ServiceSizing::TELEMETRY.samples_per_publisher() * crate::TELEMETRY_MAX_BYTES;
        assert!(
            total + telemetry < 200 * 1024 * 1024,
            "{}",
            total + telemetry
        );
    }

    #[test]
    fn names() {
        assert_eq!(
            service_names::full("t1", service_names::RAD),
            "rcmot/t1/rad"
        );
        assert_eq!(ServiceSizing::for_service("calibration").history_size, 1);
        let mut all = service_names::ALL.to_vec();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), service_names::ALL.len());
    }
}
