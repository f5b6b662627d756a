//! The rcmot channels of a recording: which iceoryx2 service each carries, its MCAP topic and
//! its versioned schema (the iceoryx2 type names of the header and of the slice elements).
//!
//! Message encoding [`RAW_ENCODING`]: the message bytes are the service's header value exactly
//! as it lies in shared memory (`#[repr(C)]`, little-endian on every supported target), followed
//! for slice services by the `len` payload elements (`len = (message bytes - header bytes) /
//! element bytes`). The schema (encoding [`LAYOUT_ENCODING`]) is named after the header's
//! iceoryx2 type name (`rcmot.Tracks.v1`); its data is a one-line JSON description
//! (`{"header":"rcmot.AdcHeader.v1","header_bytes":120,"element":"rcmot.CI16.v1","element_bytes":4}`).

use iceoryx2::prelude::ZeroCopySend;
use shm_types::{
    AdcHeader, C32, CI16, Calibration, CameraDetections, CameraFrameHeader, RadCubeHeader,
    RadarDetections, TelemetryHeader, Tracks, service_names as names,
};

/// Message encoding of every rcmot channel (see the module docs).
pub const RAW_ENCODING: &str = "rcmot.raw";
/// Schema encoding of every rcmot schema (see the module docs).
pub const LAYOUT_ENCODING: &str = "rcmot.layout";
/// Topic prefix of the rcmot channels: `/rcmot/<service>`.
pub const TOPIC_PREFIX: &str = "/rcmot/";

/// One recordable rcmot service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RcmotChannel {
    /// `adc`: `AdcHeader` + `[CI16]`.
    Adc,
    /// `rad`: `RadCubeHeader` + `[C32]` (32 MiB a frame: record only short runs).
    Rad,
    /// `ra_power`: `RadCubeHeader` + `[f32]` (the RA heatmap).
    RaPower,
    /// `radar_detections`: `RadarDetections`.
    RadarDetections,
    /// `camera_detections`: `CameraDetections`.
    CameraDetections,
    /// `calibration`: `Calibration`.
    Calibration,
    /// `tracks/fusion`: `Tracks`.
    TracksFusion,
    /// `tracks/radar`: `Tracks`.
    TracksRadar,
    /// `tracks/camera`: `Tracks`.
    TracksCamera,
    /// `telemetry`: `TelemetryHeader` + `[u8]`.
    Telemetry,
    /// `camera_frames`: `CameraFrameHeader` + `[u8]` pixels.
    CameraFrames,
}

/// The schema of one channel: names and sizes of its header and slice element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// iceoryx2 type name of the header (or of the whole value).
    pub header: &'static str,
    /// Size of the header in bytes.
    pub header_bytes: usize,
    /// iceoryx2 type name of the slice element (`None` for value services).
    pub element: Option<&'static str>,
    /// Size of one element in bytes (0 for value services).
    pub element_bytes: usize,
}

fn value<T: ZeroCopySend>() -> Layout {
    Layout {
        // SAFETY: `type_name` only returns the static name given by `#[type_name]`.
        header: unsafe { <T as ZeroCopySend>::type_name() },
        header_bytes: size_of::<T>(),
        element: None,
        element_bytes: 0,
    }
}

fn slice<H: ZeroCopySend, T: ZeroCopySend>(element: &'static str) -> Layout {
    Layout {
        element: Some(element),
        element_bytes: size_of::<T>(),
        ..value::<H>()
    }
}

impl RcmotChannel {
    /// Every channel, in a fixed order.
    pub const ALL: [RcmotChannel; 11] = [
        Self::Adc,
        Self::Rad,
        Self::RaPower,
        Self::RadarDetections,
        Self::CameraDetections,
        Self::Calibration,
        Self::TracksFusion,
        Self::TracksRadar,
        Self::TracksCamera,
        Self::Telemetry,
        Self::CameraFrames,
    ];

    /// The iceoryx2 service name (without `rcmot/<namespace>/`).
    pub fn service(self) -> &'static str {
        match self {
            Self::Adc => names::ADC,
            Self::Rad => names::RAD,
            Self::RaPower => names::RA_POWER,
            Self::RadarDetections => names::RADAR_DETECTIONS,
            Self::CameraDetections => names::CAMERA_DETECTIONS,
            Self::Calibration => names::CALIBRATION,
            Self::TracksFusion => names::TRACKS_FUSION,
            Self::TracksRadar => names::TRACKS_RADAR,
            Self::TracksCamera => names::TRACKS_CAMERA,
            Self::Telemetry => names::TELEMETRY,
            Self::CameraFrames => names::CAMERA_FRAMES,
        }
    }

    /// The channel of service `name`.
    pub fn from_service(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.service() == name)
    }

    /// The channel of MCAP topic `topic` (`/rcmot/<service>`).
    pub fn from_topic(topic: &str) -> Option<Self> {
        topic
            .strip_prefix(TOPIC_PREFIX)
            .and_then(Self::from_service)
    }

    /// The MCAP topic: `/rcmot/<service>`.
    pub fn topic(self) -> String {
        format!("{TOPIC_PREFIX}{}", self.service())
    }

    /// The layout this binary was built with (compared with a recording's schema).
    pub fn layout(self) -> Layout {
        match self {
            Self::Adc => slice::<AdcHeader, CI16>("rcmot.CI16.v1"),
            Self::Rad => slice::<RadCubeHeader, C32>("rcmot.C32.v1"),
            Self::RaPower => slice::<RadCubeHeader, f32>("f32"),
            Self::RadarDetections => value::<RadarDetections>(),
            Self::CameraDetections => value::<CameraDetections>(),
            Self::Calibration => value::<Calibration>(),
            Self::TracksFusion | Self::TracksRadar | Self::TracksCamera => value::<Tracks>(),
            Self::Telemetry => slice::<TelemetryHeader, u8>("u8"),
            Self::CameraFrames => slice::<CameraFrameHeader, u8>("u8"),
        }
    }

    /// The schema name: the header's iceoryx2 type name.
    pub fn schema_name(self) -> &'static str {
        self.layout().header
    }

    /// The schema data ([`LAYOUT_ENCODING`]): the layout as one line of JSON.
    pub fn schema_data(self) -> String {
        let l = self.layout();
        serde_json::json!({
            "header": l.header,
            "header_bytes": l.header_bytes,
            "element": l.element,
            "element_bytes": l.element_bytes,
            "encoding": "header bytes (repr(C), little-endian) followed by the slice elements",
        })
        .to_string()
    }
}

/// Reads the `T` at the start of `bytes` (a copy; `bytes` need not be aligned). `None` when
/// `bytes` is shorter than `T`.
pub fn read_value<T: rcmot_ipc::Pod>(bytes: &[u8]) -> Option<T> {
    if bytes.len() < size_of::<T>() {
        return None;
    }
    // SAFETY: `bytes` holds at least `size_of::<T>()` initialised bytes, `read_unaligned` has no
    // alignment requirement, and `T: Pod` means every bit pattern is a valid `T`.
    Some(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

/// The bytes of `value` as they lie in memory (the [`RAW_ENCODING`] of a value message).
pub fn value_bytes<T: rcmot_ipc::Pod>(value: &T) -> &[u8] {
    // SAFETY: `T: Pod` is `#[repr(C)]` plain data; reading its `size_of::<T>()` bytes through
    // a `u8` view of the same allocation, for the borrow's lifetime, is sound. Padding bytes of
    // rcmot types are explicit `reserved` fields, so no byte is uninitialised.
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The bytes of a slice of `T` (the payload part of a slice message).
pub fn slice_bytes<T: rcmot_ipc::Pod>(items: &[T]) -> &[u8] {
    // SAFETY: as in `value_bytes`, for `items.len()` contiguous values.
    unsafe { std::slice::from_raw_parts(items.as_ptr().cast::<u8>(), std::mem::size_of_val(items)) }
}

/// Copies `bytes` over `dst` (the inverse of [`value_bytes`]); false when the lengths differ.
pub fn copy_into_value<T: rcmot_ipc::Pod>(dst: &mut T, bytes: &[u8]) -> bool {
    if bytes.len() != size_of::<T>() {
        return false;
    }
    // SAFETY: `dst` is a valid, exclusive `T` of `size_of::<T>()` bytes, `bytes` has exactly
    // that length and does not overlap it (shared vs exclusive borrow); any bit pattern is a
    // valid `T` (`Pod`).
    unsafe {
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), (dst as *mut T).cast::<u8>(), bytes.len())
    };
    true
}

/// Copies `bytes` over the first elements of `dst`; returns the number of elements written, or
/// `None` when `bytes` is not a whole number of elements or does not fit.
pub fn copy_into_slice<T: rcmot_ipc::Pod>(dst: &mut [T], bytes: &[u8]) -> Option<usize> {
    let size = size_of::<T>().max(1);
    if !bytes.len().is_multiple_of(size) || bytes.len() / size > dst.len() {
        return None;
    }
    // SAFETY: `dst` holds at least `bytes.len() / size` elements (checked), the regions do not
    // overlap, and any bit pattern is a valid `T` (`Pod`).
    unsafe {
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst.as_mut_ptr().cast::<u8>(), bytes.len())
    };
    Some(bytes.len() / size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_round_trips_its_names() {
        for c in RcmotChannel::ALL {
            assert_eq!(RcmotChannel::from_service(c.service()), Some(c));
            assert_eq!(RcmotChannel::from_topic(&c.topic()), Some(c));
            assert!(c.schema_name().starts_with("rcmot."), "{c:?}");
        }
        assert_eq!(RcmotChannel::TracksFusion.schema_name(), "rcmot.Tracks.v1");
        assert_eq!(RcmotChannel::Adc.layout().header_bytes, 120);
        assert_eq!(RcmotChannel::Adc.layout().element_bytes, 4);
        assert_eq!(RcmotChannel::from_service("nope"), None);
    }

    #[test]
    fn value_bytes_round_trip() {
        let mut t = Tracks::EMPTY;
        t.count = 3;
        t.frame.seq = 77;
        let b = value_bytes(&t).to_vec();
        let back: Tracks = read_value(&b).unwrap();
        assert_eq!(back, t);
        let mut dst = Tracks::EMPTY;
        assert!(copy_into_value(&mut dst, &b));
        assert_eq!(dst.frame.seq, 77);
        assert!(!copy_into_value(&mut dst, &b[1..]));
        assert!(read_value::<Tracks>(&b[..10]).is_none());
        let xs = [CI16 { re: 1, im: -2 }; 3];
        let mut ys = [CI16::default(); 4];
        assert_eq!(copy_into_slice(&mut ys, slice_bytes(&xs)), Some(3));
        assert_eq!(ys[2], CI16 { re: 1, im: -2 });
        assert_eq!(copy_into_slice(&mut ys[..2], slice_bytes(&xs)), None);
    }
}
