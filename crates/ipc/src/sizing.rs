//! Per-run service sizing overrides and memory locking, as the supervisor hands them to every
//! child in the environment.
//!
//! - `RCMOT_SERVICE_SIZING` ([`SERVICE_SIZING_ENV`]): `service:field=value,field=value;service:...`,
//!   from a pipeline file's `[services.<name>]` tables. [`IpcNode::new`](crate::IpcNode::new)
//!   parses it (a malformed value is an error naming the entry) and every service the node opens
//!   uses [`SizingOverrides::apply`] on the sizing its caller passed, so every process of a run,
//!   and the supervisor, agree on one sizing per service.
//! - `RCMOT_MLOCKALL=1` ([`MLOCKALL_ENV`]): [`ProcessContext::start`](crate::ProcessContext::start)
//!   calls [`lock_memory`] (`mlockall(MCL_CURRENT | MCL_FUTURE)`), which warns and leaves memory
//!   pageable when not permitted.
//!
//! ```
//! use rcmot_ipc::SizingOverrides;
//! use shm_types::ServiceSizing;
//! let o = SizingOverrides::parse("rad:subscriber_max_buffer_size=2,max_loaned_samples=2").unwrap();
//! let rad = o.apply("rad", ServiceSizing::RAD);
//! assert_eq!(rad.subscriber_max_buffer_size, 2);
//! assert_eq!(rad.max_subscribers, ServiceSizing::RAD.max_subscribers);
//! assert_eq!(o.apply("adc", ServiceSizing::ADC), ServiceSizing::ADC);
//! assert_eq!(o.to_env(), "rad:subscriber_max_buffer_size=2,max_loaned_samples=2");
//! ```

use std::collections::BTreeMap;

use shm_types::{ServiceSizing, service_names};

/// Environment variable with the service sizing overrides of a run.
pub const SERVICE_SIZING_ENV: &str = "RCMOT_SERVICE_SIZING";
/// Environment variable asking a process to lock its memory (`1`).
pub const MLOCKALL_ENV: &str = "RCMOT_MLOCKALL";

/// The sizing fields that can be overridden, in [`ServiceSizing`] order.
pub const SIZING_FIELDS: [&str; 7] = [
    "max_publishers",
    "max_subscribers",
    "subscriber_max_buffer_size",
    "subscriber_max_borrowed_samples",
    "history_size",
    "max_loaned_samples",
    "max_nodes",
];

/// Largest accepted value of any sizing field (queues, subscribers, loans, history, nodes):
/// iceoryx2 preallocates every sample these allow, so an unbounded value is an unbounded
/// /dev/shm (and RSS) allocation.
pub const MAX_SIZING_VALUE: usize = 64;
/// Largest accepted `max_nodes`.
pub const MAX_SIZING_NODES: usize = 256;
/// Ceiling on the /dev/shm bytes one publisher of a service preallocates
/// ([`service_shm_bytes`]).
pub const SERVICE_SHM_CEILING_BYTES: u64 = 512 << 20;
/// Ceiling on the /dev/shm bytes all services of a pipeline preallocate together.
pub const PIPELINE_SHM_CEILING_BYTES: u64 = 1 << 30;

/// Bytes of one sample of `service` with the default radar profile (256 samples, 64 loops,
/// 3 TX × 4 RX, 256 azimuth bins) and the fixed-size messages: what [`service_shm_bytes`]
/// multiplies the preallocated sample count with.
pub fn nominal_sample_bytes(service: &str) -> u64 {
    use service_names as n;
    let bytes = match service {
        n::ADC => 64 * 3 * 4 * 256 * 4,
        n::RAD => 256 * 256 * 64 * 8,
        n::RA_POWER => 256 * 256 * 4,
        n::RADAR_DETECTIONS | n::CAMERA_DETECTIONS => {
            size_of::<shm_types::RadarDetections>().max(size_of::<shm_types::CameraDetections>())
        }
        n::CALIBRATION => size_of::<shm_types::Calibration>(),
        n::TELEMETRY => shm_types::TELEMETRY_MAX_BYTES,
        n::CAMERA_FRAMES => shm_types::DEFAULT_MAX_FRAME_BYTES,
        _ => size_of::<shm_types::Tracks>(),
    };
    bytes as u64
}

/// /dev/shm bytes one publisher of `service` preallocates with `sizing`
/// (`samples_per_publisher × nominal_sample_bytes`, saturating).
pub fn service_shm_bytes(service: &str, sizing: &ServiceSizing) -> u64 {
    service_shm_bytes_with(sizing, nominal_sample_bytes(service))
}

/// [`service_shm_bytes`] with samples of `sample_bytes` (a pipeline's own maximum, e.g. its
/// `[camera]` frame size for `camera_frames`).
pub fn service_shm_bytes_with(sizing: &ServiceSizing, sample_bytes: u64) -> u64 {
    let samples = sizing
        .max_subscribers
        .saturating_mul(
            sizing
                .subscriber_max_buffer_size
                .saturating_add(sizing.subscriber_max_borrowed_samples),
        )
        .saturating_add(sizing.history_size)
        .saturating_add(sizing.max_loaned_samples);
    (samples as u64).saturating_mul(sample_bytes)
}

/// Checks one sizing field value: the ≥ 1 fields and the upper bounds
/// ([`MAX_SIZING_VALUE`], [`MAX_SIZING_NODES`]). The error says what is allowed.
pub fn check_field(field: &str, value: usize) -> Result<(), String> {
    let at_least_one = [
        "max_publishers",
        "max_subscribers",
        "subscriber_max_buffer_size",
        "max_nodes",
    ];
    if value == 0 && at_least_one.contains(&field) {
        return Err(format!("{field} must be ≥ 1"));
    }
    let max = if field == "max_nodes" {
        MAX_SIZING_NODES
    } else {
        MAX_SIZING_VALUE
    };
    if value > max {
        return Err(format!("{field} = {value} is more than the maximum {max}"));
    }
    Ok(())
}

/// Checks a whole service sizing against [`SERVICE_SHM_CEILING_BYTES`].
pub fn check_service(service: &str, sizing: &ServiceSizing) -> Result<(), String> {
    check_service_with(sizing, nominal_sample_bytes(service))
}

/// [`check_service`] with samples of `sample_bytes`.
pub fn check_service_with(sizing: &ServiceSizing, sample_bytes: u64) -> Result<(), String> {
    let bytes = service_shm_bytes_with(sizing, sample_bytes);
    if bytes > SERVICE_SHM_CEILING_BYTES {
        return Err(format!(
            "this sizing preallocates {} samples of {} KiB = {} MiB of /dev/shm per publisher, \
             more than the ceiling of {} MiB",
            bytes / sample_bytes.max(1),
            sample_bytes >> 10,
            bytes >> 20,
            SERVICE_SHM_CEILING_BYTES >> 20
        ));
    }
    Ok(())
}

/// Error parsing [`SERVICE_SIZING_ENV`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{SERVICE_SIZING_ENV} entry {entry:?}: {reason}")]
pub struct SizingEnvError {
    /// The offending `service:field=value,...` entry.
    pub entry: String,
    /// What is wrong with it.
    pub reason: String,
}

/// Overrides of some sizing fields of one service (`None` = keep the caller's value).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SizingPatch(pub [Option<usize>; 7]);

impl SizingPatch {
    /// Sets field `name` (one of [`SIZING_FIELDS`]); false for an unknown name.
    pub fn set(&mut self, name: &str, value: usize) -> bool {
        match SIZING_FIELDS.iter().position(|f| *f == name) {
            Some(i) => {
                if let Some(slot) = self.0.get_mut(i) {
                    *slot = Some(value);
                }
                true
            }
            None => false,
        }
    }

    /// `base` with the fields set here replaced.
    pub fn apply(&self, base: ServiceSizing) -> ServiceSizing {
        let [p, s, b, bo, h, l, n] = self.0;
        ServiceSizing {
            max_publishers: p.unwrap_or(base.max_publishers),
            max_subscribers: s.unwrap_or(base.max_subscribers),
            subscriber_max_buffer_size: b.unwrap_or(base.subscriber_max_buffer_size),
            subscriber_max_borrowed_samples: bo.unwrap_or(base.subscriber_max_borrowed_samples),
            history_size: h.unwrap_or(base.history_size),
            max_loaned_samples: l.unwrap_or(base.max_loaned_samples),
            max_nodes: n.unwrap_or(base.max_nodes),
        }
    }

    /// True when no field is set.
    pub fn is_empty(&self) -> bool {
        self.0.iter().all(Option::is_none)
    }
}

/// Sizing overrides by service name (see the module docs).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SizingOverrides {
    by_service: BTreeMap<String, SizingPatch>,
}

impl SizingOverrides {
    /// No overrides.
    pub fn none() -> Self {
        Self::default()
    }

    /// Reads [`SERVICE_SIZING_ENV`] (unset or empty = no overrides).
    pub fn from_env() -> Result<Self, SizingEnvError> {
        match std::env::var(SERVICE_SIZING_ENV) {
            Ok(v) => Self::parse(&v),
            Err(_) => Ok(Self::none()),
        }
    }

    /// Parses `service:field=value,field=value;service:...`. Services must be names of
    /// [`shm_types::service_names::ALL`], fields names of [`SIZING_FIELDS`], values integers;
    /// `max_publishers`, `max_subscribers`, `subscriber_max_buffer_size` and `max_nodes` ≥ 1.
    pub fn parse(text: &str) -> Result<Self, SizingEnvError> {
        let mut by_service: BTreeMap<String, SizingPatch> = BTreeMap::new();
        for entry in text.split(';').map(str::trim).filter(|e| !e.is_empty()) {
            let bad = |reason: String| SizingEnvError {
                entry: entry.to_owned(),
                reason,
            };
            let Some((service, fields)) = entry.split_once(':') else {
                return Err(bad("expected service:field=value,...".into()));
            };
            let service = service.trim();
            if !service_names::ALL.contains(&service) {
                return Err(bad(format!(
                    "unknown service {service:?}; known: {}",
                    service_names::ALL.join(", ")
                )));
            }
            let patch = by_service.entry(service.to_owned()).or_default();
            for kv in fields.split(',').map(str::trim).filter(|f| !f.is_empty()) {
                let Some((k, v)) = kv.split_once('=') else {
                    return Err(bad(format!("{kv:?}: expected field=value")));
                };
                let (k, v) = (k.trim(), v.trim());
                let value: usize = v
                    .parse()
                    .map_err(|_| bad(format!("{k}: {v:?} is not a non-negative integer")))?;
                if !patch.set(k, value) {
                    return Err(bad(format!(
                        "unknown field {k:?}; known: {}",
                        SIZING_FIELDS.join(", ")
                    )));
                }
                check_field(k, value).map_err(bad)?;
            }
            check_service(service, &patch.apply(ServiceSizing::for_service(service)))
                .map_err(bad)?;
        }
        by_service.retain(|_, p| !p.is_empty());
        Ok(Self { by_service })
    }

    /// Sets field `field` of `service` (builders, the supervisor); false for an unknown field.
    pub fn set(&mut self, service: &str, field: &str, value: usize) -> bool {
        self.by_service
            .entry(service.to_owned())
            .or_default()
            .set(field, value)
    }

    /// The sizing of `service`: `base` (what the caller would use) with this run's overrides.
    pub fn apply(&self, service: &str, base: ServiceSizing) -> ServiceSizing {
        self.by_service
            .get(service)
            .map_or(base, |patch| patch.apply(base))
    }

    /// True when nothing is overridden.
    pub fn is_empty(&self) -> bool {
        self.by_service.values().all(SizingPatch::is_empty)
    }

    /// The [`SERVICE_SIZING_ENV`] value that [`SizingOverrides::parse`] reads back.
    pub fn to_env(&self) -> String {
        self.by_service
            .iter()
            .filter(|(_, p)| !p.is_empty())
            .map(|(service, patch)| {
                let kv: Vec<String> = SIZING_FIELDS
                    .iter()
                    .zip(patch.0)
                    .filter_map(|(k, v)| v.map(|v| format!("{k}={v}")))
                    .collect();
                format!("{service}:{}", kv.join(","))
            })
            .collect::<Vec<_>>()
            .join(";")
    }
}

/// True when [`MLOCKALL_ENV`] asks for locked memory (`1`, `true`, `yes`).
pub fn mlockall_requested() -> bool {
    std::env::var(MLOCKALL_ENV)
        .map(|v| matches!(v.trim(), "1" | "true" | "yes"))
        .unwrap_or(false)
}

/// Whether the effective capability set holds CAP_IPC_LOCK (`/proc/self/status` `CapEff`).
fn has_cap_ipc_lock() -> bool {
    const CAP_IPC_LOCK: u32 = 14;
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        })
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

/// Locks the process's current and future memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`), so
/// shared-memory tensors and stacks are never paged out or faulted in on the frame path.
/// Returns `Ok(())` when locked, `Err(warning)` (a sentence naming the reason and the fix) when
/// not permitted. Without CAP_IPC_LOCK and with a finite `RLIMIT_MEMLOCK` it does not try:
/// with `MCL_FUTURE` set, every later mapping beyond the limit (a 32 MiB RAD sample) would fail.
pub fn lock_memory() -> Result<(), String> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the stack-local struct it is given.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) };
    if rc == 0 && lim.rlim_cur != libc::RLIM_INFINITY && !has_cap_ipc_lock() {
        return Err(format!(
            "mlockall not permitted: RLIMIT_MEMLOCK is {} KiB and the process lacks CAP_IPC_LOCK; \
             memory stays pageable (raise `ulimit -l` to unlimited or grant CAP_IPC_LOCK)",
            lim.rlim_cur / 1024
        ));
    }
    // SAFETY: plain syscall with valid flags; no memory is passed.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "mlockall not permitted ({}); memory stays pageable (raise `ulimit -l` or grant \
             CAP_IPC_LOCK)",
            std::io::Error::last_os_error()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_apply_and_round_trip() {
        let o = SizingOverrides::parse(
            " rad:subscriber_max_buffer_size=2 , max_loaned_samples=3 ; telemetry:history_size=0",
        )
        .unwrap();
        let rad = o.apply("rad", ServiceSizing::RAD);
        assert_eq!(rad.subscriber_max_buffer_size, 2);
        assert_eq!(rad.max_loaned_samples, 3);
        assert_eq!(rad.max_nodes, ServiceSizing::RAD.max_nodes);
        assert_eq!(o.apply("adc", ServiceSizing::ADC), ServiceSizing::ADC);
        let back = SizingOverrides::parse(&o.to_env()).unwrap();
        assert_eq!(back, o);
        assert!(SizingOverrides::parse("").unwrap().is_empty());
        let mut built = SizingOverrides::none();
        assert!(built.set("rad", "subscriber_max_buffer_size", 2));
        assert!(built.set("rad", "max_loaned_samples", 3));
        assert!(built.set("telemetry", "history_size", 0));
        assert!(!built.set("rad", "buffer", 1));
        assert_eq!(built, o);
    }

    #[test]
    fn default_sizings_fit_their_ceilings() {
        let mut total = 0u64;
        for name in service_names::ALL {
            let s = ServiceSizing::for_service(name);
            check_service(name, &s).unwrap();
            total += service_shm_bytes(name, &s);
        }
        assert!(total <= PIPELINE_SHM_CEILING_BYTES, "{total}");
        // RAD: 2 × (1 + 1) + 0 + 1 = 5 samples of 32 MiB.
        assert_eq!(
            service_shm_bytes("rad", &ServiceSizing::RAD),
            5 * (32 << 20)
        );
    }

    #[test]
    fn bad_entries_name_the_entry_and_the_problem() {
        for (text, needle) in [
            ("radd:history_size=1", "unknown service \"radd\""),
            ("rad:buffer=1", "unknown field \"buffer\""),
            ("rad:history_size=x", "not a non-negative integer"),
            ("rad:max_subscribers=0", "must be ≥ 1"),
            ("rad", "expected service:field=value"),
            (
                "rad:subscriber_max_buffer_size=100000",
                "more than the maximum 64",
            ),
            ("rad:subscriber_max_buffer_size=20", "ceiling"),
            ("rad:history_size", "expected field=value"),
        ] {
            let e = SizingOverrides::parse(text).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains(needle), "{text}: {msg}");
            assert!(msg.contains(SERVICE_SIZING_ENV), "{msg}");
        }
    }
}
