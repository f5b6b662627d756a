//! Sized pub/sub services with paired event ("wake") services.
//!
//! Every data service of [`shm_types::service_names`] is opened with its explicit
//! [`ServiceSizing`] (every field set, `AllocationStrategy::Static`, slices sized to the full frame
//! at creation), so `/dev/shm` use is known up front. A publisher notifies the data service's
//! *wake service* after each send with an [`EventId`] naming the data service; a consumer waits
//! on one [`Inbox`] (one iceoryx2 `Listener`, a blocking `timed_wait`, no polling, no WaitSet)
//! and then drains its subscribers.
//!
//! Wake services group the inputs that one consumer waits on together, so no process ever needs
//! more than one Listener (see [`wake_service`]): `wake/adc`, `wake/rad`, `wake/detections`
//! (radar detections, camera detections, calibration: what `calibrate` and `track` wait on),
//! `wake/tracks`, `wake/telemetry`.

use std::borrow::Cow;
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use shm_types::{ServiceSizing, service_names as names};

use crate::node::IpcNode;

/// Marker for shared-memory payload types for which **every bit pattern is a valid value**
/// (plain integers and floats, arrays and `#[repr(C)]` structs of them, no `bool`, no enums, no
/// references).
///
/// # Safety
/// Implementors guarantee the above. rcmot relies on it to hand out `&mut T` views of loaned
/// shared memory, which always holds defined bytes (mapped pages zeroed by the kernel at
/// creation, or an earlier sample's data) without a tensor-sized initialisation per frame.
pub unsafe trait Pod: Copy + Default + Debug + ZeroCopySend + 'static {}

// SAFETY: plain integers/floats: every bit pattern is a value.
unsafe impl Pod for u8 {}
// SAFETY: as above.
unsafe impl Pod for f32 {}
// SAFETY: `#[repr(C)]` pair of i16.
unsafe impl Pod for shm_types::CI16 {}
// SAFETY: `#[repr(C)]` pair of f32.
unsafe impl Pod for shm_types::C32 {}
// SAFETY: `#[repr(C)]`; FrameHeader (u64/u32 fields), u32 counts, detections made of f32/u16/u8.
unsafe impl Pod for shm_types::RadarDetections {}
// SAFETY: `#[repr(C)]`; FrameHeader, u32 fields, detections made of f32/u8.
unsafe impl Pod for shm_types::CameraDetections {}
// SAFETY: `#[repr(C)]`; FrameHeader, u64/u32/f32/f64 fields only.
unsafe impl Pod for shm_types::Calibration {}
// SAFETY: `#[repr(C)]`; FrameHeader, u64/u32 fields, tracks of u64/f32/u32/u8 (state and class
// are stored as raw u8, not as enums).
unsafe impl Pod for shm_types::Tracks {}
// SAFETY: `#[repr(C)]`; FrameHeader, u64/u32 fields, site tracks of u64/f32/u32/u8 fields without
// padding (sizes pinned in shm_types); class and state are raw u8.
unsafe impl Pod for shm_types::SiteTracks {}
// SAFETY: `#[repr(C)]`; u64/u32 fields and a u64 array.
unsafe impl Pod for shm_types::FrameHeader {}
// SAFETY: `#[repr(C)]`; FrameHeader and u32/u64 fields.
unsafe impl Pod for shm_types::AdcHeader {}
// SAFETY: `#[repr(C)]`; FrameHeader and u32/f32 fields.
unsafe impl Pod for shm_types::RadCubeHeader {}
// SAFETY: `repr(C)` integers and a `FrameHeader` only, no padding (size pinned at 128 bytes).
unsafe impl Pod for shm_types::CameraFrameHeader {}
// SAFETY: `#[repr(C)]`; FrameHeader, a byte array and u32/u64 fields.
unsafe impl Pod for shm_types::TelemetryHeader {}

/// Wake (event) service of a data service: the inputs one consumer waits on share one; a name
/// outside [`shm_types::service_names`] gets its own `wake/<name>`.
pub fn wake_service(service: &str) -> Cow<'static, str> {
    match service {
        names::ADC => Cow::Borrowed("wake/adc"),
        names::RAD => Cow::Borrowed("wake/rad"),
        names::RADAR_DETECTIONS | names::CAMERA_DETECTIONS | names::CALIBRATION => {
            Cow::Borrowed("wake/detections")
        }
        names::TELEMETRY => Cow::Borrowed("wake/telemetry"),
        names::TRACKS_FUSION | names::TRACKS_RADAR | names::TRACKS_CAMERA => {
            Cow::Borrowed("wake/tracks")
        }
        names::LOCKSTEP_ACK | names::LOCKSTEP_TURN => Cow::Borrowed("wake/lockstep"),
        other => Cow::Owned(format!("wake/{other}")),
    }
}

/// The [`EventId`] a publisher of `service` notifies with: its index in
/// [`shm_types::service_names::ALL`] (unknown names get `ALL.len()`).
pub fn event_id_of(service: &str) -> usize {
    names::ALL
        .iter()
        .position(|n| *n == service)
        .unwrap_or(names::ALL.len())
}

/// Largest event id used (see [`event_id_of`]).
const EVENT_ID_MAX: usize = 15;
/// Notifiers per wake service: every producer of the group plus restarted instances whose dead
/// predecessors were not cleaned up yet.
const WAKE_MAX_NOTIFIERS: usize = 16;
/// Listeners per wake service: consumers plus spares (tests, recorders).
const WAKE_MAX_LISTENERS: usize = 8;
/// Nodes per wake service.
const WAKE_MAX_NODES: usize = 24;
/// How long opening retries while another process is creating the same service.
const OPEN_RETRY: Duration = Duration::from_millis(500);

/// Errors of opening a service or creating a port on it.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The service name is not valid for iceoryx2.
    #[error("invalid service name {service:?}: {reason}")]
    InvalidName {
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The pub/sub service could not be opened or created (incompatible type or sizing of an
    /// existing service, permissions, ...).
    #[error("opening pub/sub service {service:?}: {reason}")]
    Service {
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The event (wake) service could not be opened or created.
    #[error("opening event service {service:?}: {reason}")]
    Event {
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A publisher, subscriber, notifier or listener port could not be created (e.g. the
    /// service's maximum number of publishers is reached by a dead, not yet cleaned up process).
    #[error("creating {port} on {service:?}: {reason}")]
    Port {
        /// Port kind.
        port: &'static str,
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// An [`Inbox`] was asked to wait on services that belong to different wake services.
    #[error("services {0:?} do not share one wake service; use one Inbox per wake service")]
    MixedWakeServices(Vec<String>),
}

/// Errors of publishing.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// No sample could be loaned (all preallocated samples in use, or longer than the maximum).
    #[error("loaning a sample on {service:?}: {reason}")]
    Loan {
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The loaned sample could not be delivered.
    #[error("sending on {service:?}: {reason}")]
    Send {
        /// Full service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
}

/// Errors of receiving.
#[derive(Debug, thiserror::Error)]
#[error("receiving on {service:?}: {reason}")]
pub struct ReceiveError {
    /// Full service name.
    pub service: String,
    /// iceoryx2's reason.
    pub reason: String,
}

/// Errors of waiting on an [`Inbox`].
#[derive(Debug, thiserror::Error)]
#[error("waiting on {service:?}: {reason}")]
pub struct WaitError {
    /// Full wake service name.
    pub service: String,
    /// iceoryx2's reason.
    pub reason: String,
}

fn service_name(full: &str) -> Result<ServiceName, OpenError> {
    ServiceName::new(full).map_err(|e| OpenError::InvalidName {
        service: full.to_owned(),
        reason: format!("{e:?}"),
    })
}

/// Runs `f` until it succeeds or [`OPEN_RETRY`] has passed (another process may be creating the
/// same service at this moment); returns the last error.
fn retry_open<T, E: Debug>(mut f: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    let start = Instant::now();
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() >= OPEN_RETRY => return Err(e),
            Err(e) => {
                tracing::debug!(error = ?e, "service open failed, retrying");
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

/// An `open_or_create` failure that says the service hangs in creation (its static config was
/// never finalised).
trait HangsInCreation {
    fn hangs_in_creation(&self) -> bool;
}

impl HangsInCreation for PublishSubscribeOpenOrCreateError {
    fn hangs_in_creation(&self) -> bool {
        matches!(
            self,
            Self::PublishSubscribeOpenError(PublishSubscribeOpenError::HangsInCreation)
                | Self::PublishSubscribeCreateError(PublishSubscribeCreateError::HangsInCreation)
        )
    }
}

impl HangsInCreation for EventOpenOrCreateError {
    fn hangs_in_creation(&self) -> bool {
        matches!(self, Self::EventOpenError(EventOpenError::HangsInCreation))
    }
}

/// [`retry_open`] for a service's `open_or_create`: a service that still hangs in creation
/// after it (a process was killed while creating it, so it would hang for good) has its
/// unfinalised static config removed when no other live node holds a tag of it
/// ([`crate::stale::remove_stale_service_configs`]) and is opened once more.
fn retry_open_service<T, E: Debug + HangsInCreation>(
    node: &IpcNode,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<T, E> {
    match retry_open(&mut f) {
        Err(e) if e.hangs_in_creation() => {
            let removed = crate::stale::remove_stale_service_configs(
                node.node().config(),
                Some(node.node().id().value()),
            );
            if removed == 0 {
                return Err(e);
            }
            retry_open(f)
        }
        r => r,
    }
}

/// Opens (or creates) the pub/sub service `$service` with payload `$p`, header `$h` and every
/// sizing field set explicitly (the caller's `$sizing` with the node's run overrides, see
/// [`IpcNode::sizing`]); evaluates to `Result<(String, PortFactory, ServiceSizing), OpenError>`.
macro_rules! open_pubsub {
    ($node:expr, $service:expr, $sizing:expr, $p:ty, $h:ty) => {{
        let node: &IpcNode = $node;
        let sizing: ServiceSizing = node.sizing($service, $sizing);
        let full = node.full_name($service);
        match service_name(&full) {
            Err(e) => Err(e),
            Ok(name) => retry_open_service(node, || {
                node.node()
                    .service_builder(&name)
                    .publish_subscribe::<$p>()
                    .user_header::<$h>()
                    .max_publishers(sizing.max_publishers)
                    .max_subscribers(sizing.max_subscribers)
                    .subscriber_max_buffer_size(sizing.subscriber_max_buffer_size)
                    .subscriber_max_borrowed_samples(sizing.subscriber_max_borrowed_samples)
                    .history_size(sizing.history_size)
                    .max_nodes(sizing.max_nodes)
                    .enable_safe_overflow(true)
                    .open_or_create()
            })
            .map(|factory| (full.clone(), factory, sizing))
            .map_err(|e| OpenError::Service {
                service: full.clone(),
                reason: format!("{e:?} (sizing {sizing:?})"),
            }),
        }
    }};
}

fn open_event(
    node: &IpcNode,
    wake: &str,
) -> Result<
    (
        String,
        iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    ),
    OpenError,
> {
    let full = node.full_name(wake);
    let name = service_name(&full)?;
    let factory = retry_open_service(node, || {
        node.node()
            .service_builder(&name)
            .event()
            .max_notifiers(WAKE_MAX_NOTIFIERS)
            .max_listeners(WAKE_MAX_LISTENERS)
            .max_nodes(WAKE_MAX_NODES)
            .event_id_max_value(EVENT_ID_MAX)
            .open_or_create()
    })
    .map_err(|e| OpenError::Event {
        service: full.clone(),
        reason: format!("{e:?}"),
    })?;
    Ok((full, factory))
}

/// The notifying half of a wake service, owned by every publisher.
#[derive(Debug)]
pub struct Waker {
    service: String,
    notifier: Notifier<ipc::Service>,
    event_id: EventId,
}

impl Waker {
    /// Opens the wake service of data service `service` (see [`wake_service`]).
    pub fn open(node: &IpcNode, service: &str) -> Result<Self, OpenError> {
        let (full, factory) = open_event(node, &wake_service(service))?;
        let notifier =
            retry_open(|| factory.notifier_builder().create()).map_err(|e| OpenError::Port {
                port: "notifier",
                service: full.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            service: full,
            notifier,
            event_id: EventId::new(event_id_of(service)),
        })
    }

    /// Wakes every listener of the wake service. A failure is logged at debug level and
    /// ignored: the data was sent, a consumer still sees it on its next wake-up or timeout.
    pub fn notify(&self) {
        if let Err(e) = self.notifier.notify_with_custom_event_id(self.event_id) {
            tracing::debug!(service = %self.service, error = ?e, "notify failed");
        }
    }
}

/// The waiting half: one Listener on one wake service.
#[derive(Debug)]
pub struct Inbox {
    service: String,
    listener: Listener<ipc::Service>,
}

/// The set of data services that signalled during one wait, as a bit mask of
/// [`event_id_of`] values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Woken(pub u32);

impl Woken {
    /// True if `service` signalled.
    pub fn contains(self, service: &str) -> bool {
        let id = event_id_of(service);
        id < 32 && self.0 & (1 << id) != 0
    }

    /// True if nothing signalled (timeout or signal).
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// One [`Inbox`] per wake group of a set of data services, for an observer that drains many
/// services of several groups (the recorder, the bridge): [`InboxSet::wait`] waits on the
/// first group's inbox for at most one poll period and collects the others' notifications
/// without blocking, so a service of another group waits at most that long.
#[derive(Debug)]
pub struct InboxSet {
    inboxes: Vec<Inbox>,
}

impl InboxSet {
    /// Opens one inbox for each distinct wake service of `services`.
    pub fn open<'a>(
        node: &IpcNode,
        services: impl IntoIterator<Item = &'a str>,
    ) -> Result<Self, OpenError> {
        let mut groups: Vec<(Cow<'static, str>, &str)> = Vec::new();
        for service in services {
            let g = wake_service(service);
            if !groups.iter().any(|(name, _)| *name == g) {
                groups.push((g, service));
            }
        }
        let inboxes = groups
            .iter()
            .map(|(_, service)| Inbox::open(node, &[service]))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { inboxes })
    }

    /// Waits on the first inbox for at most `timeout.min(poll)` (sleeps `poll` after a failed
    /// wait, logged at debug level), then collects the other inboxes' notifications; with no
    /// inbox, sleeps `timeout.min(poll)`.
    pub fn wait(&self, timeout: Duration, poll: Duration) {
        if let Some((first, rest)) = self.inboxes.split_first() {
            if let Err(e) = first.wait(timeout.min(poll)) {
                tracing::debug!(error = %e, "inbox wait failed");
                std::thread::sleep(poll);
            }
            for i in rest {
                let _ = i.try_wait();
            }
        } else {
            std::thread::sleep(timeout.min(poll));
        }
    }
}

impl Inbox {
    /// Opens a listener on the wake service shared by `services` (all must map to the same one).
    pub fn open(node: &IpcNode, services: &[&str]) -> Result<Self, OpenError> {
        let first = services
            .first()
            .map(|s| wake_service(s))
            .unwrap_or(Cow::Borrowed("wake/tracks"));
        if services.iter().any(|s| wake_service(s) != first) {
            return Err(OpenError::MixedWakeServices(
                services.iter().map(|s| s.to_string()).collect(),
            ));
        }
        let (full, factory) = open_event(node, &first)?;
        let listener =
            retry_open(|| factory.listener_builder().create()).map_err(|e| OpenError::Port {
                port: "listener",
                service: full.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            service: full,
            listener,
        })
    }

    /// Blocks until a producer of the wake service notifies, or `timeout` passes, or a signal
    /// interrupts the wait. Returns which data services signalled (empty on timeout/signal).
    pub fn wait(&self, timeout: Duration) -> Result<Woken, WaitError> {
        let mut woken = 0u32;
        let collect = |a: EventActivation| {
            let id = a.id.as_value();
            if id < 32 {
                woken |= 1 << id;
            }
        };
        match self.listener.timed_wait(collect, timeout) {
            Ok(_) => Ok(Woken(woken)),
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(Woken(woken)),
            Err(e) => Err(WaitError {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Collects pending notifications without blocking.
    pub fn try_wait(&self) -> Result<Woken, WaitError> {
        let mut woken = 0u32;
        let collect = |a: EventActivation| {
            let id = a.id.as_value();
            if id < 32 {
                woken |= 1 << id;
            }
        };
        match self.listener.try_wait(collect) {
            Ok(_) => Ok(Woken(woken)),
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(Woken(woken)),
            Err(e) => Err(WaitError {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }
}

/// Publisher of a `[T]` slice with user header `H` (ADC frames, RAD cubes, telemetry).
#[derive(Debug)]
pub struct SlicePublisher<T: Pod, H: Pod> {
    service: String,
    publisher: Publisher<ipc::Service, [T], H>,
    waker: Waker,
    max_len: usize,
}

/// A loaned slice sample: fill [`SliceLoan::payload_mut`] and [`SliceLoan::header_mut`], then
/// [`SliceLoan::send`]. Dropping it unsent returns the memory.
pub struct SliceLoan<'p, T: Pod, H: Pod> {
    owner: &'p SlicePublisher<T, H>,
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<T>], H>,
}

impl<T: Pod, H: Pod> SlicePublisher<T, H> {
    /// Opens `service` with `sizing` and a publisher whose samples hold up to `max_len`
    /// elements, preallocated (static allocation strategy).
    pub fn open(
        node: &IpcNode,
        service: &str,
        sizing: &ServiceSizing,
        max_len: usize,
    ) -> Result<Self, OpenError> {
        let (full, factory, sizing) = open_pubsub!(node, service, sizing, [T], H)?;
        let publisher = retry_open(|| {
            factory
                .publisher_builder()
                .initial_max_slice_len(max_len.max(1))
                .allocation_strategy(AllocationStrategy::Static)
                .max_loaned_samples(sizing.max_loaned_samples)
                .create()
        })
        .map_err(|e| OpenError::Port {
            port: "publisher",
            service: full.clone(),
            reason: format!("{e:?}"),
        })?;
        let waker = Waker::open(node, service)?;
        Ok(Self {
            service: full,
            publisher,
            waker,
            max_len,
        })
    }

    /// Full service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Maximum slice length.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Connects subscribers that joined since the last send and delivers the history to them
    /// (iceoryx2 does this implicitly on send; a rarely-sending publisher such as the
    /// calibration calls this once per loop iteration). Failures are logged at debug level.
    pub fn update_connections(&self) {
        if let Err(e) = self.publisher.update_connections() {
            tracing::debug!(service = %self.service, error = ?e, "update_connections failed");
        }
    }

    /// Loans a sample of `len` elements (no allocation, no initialisation).
    pub fn loan(&self, len: usize) -> Result<SliceLoan<'_, T, H>, PublishError> {
        let sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| PublishError::Loan {
                service: self.service.clone(),
                reason: format!("{e:?} (len {len}, max {})", self.max_len),
            })?;
        Ok(SliceLoan {
            owner: self,
            sample,
        })
    }

    /// Faults in the publisher's whole data segment (every sample slot) before the first
    /// frame, so that no frame pays for first-touch page faults (see [`crate::prefault`]).
    /// Call once at start-up, before the first loan. Returns the bytes made resident; an error
    /// is worth a warning only (the frames still flow).
    pub fn prefault(&self) -> Result<usize, PublishError> {
        let mut loan = self.loan(self.max_len)?;
        let payload = loan.payload_uninit_mut();
        let bytes = std::mem::size_of_val(payload);
        // SAFETY: the loaned chunk is `bytes` long, exclusively ours while `loan` lives, and
        // `u8` has no invalid bit patterns; `populate_mapping_of` writes at most zeros into it.
        let raw =
            unsafe { std::slice::from_raw_parts_mut(payload.as_mut_ptr().cast::<u8>(), bytes) };
        let done = crate::prefault::populate_mapping_of(raw).map_err(|e| PublishError::Loan {
            service: self.service.clone(),
            reason: format!("prefault: {e}"),
        })?;
        drop(loan); // unsent: the slot goes back to the pool
        Ok(done.bytes())
    }

    /// [`SlicePublisher::prefault`], logging the outcome (info when done, a warning when not).
    pub fn prefault_or_warn(&self) {
        let t0 = std::time::Instant::now();
        match self.prefault() {
            Ok(bytes) => tracing::info!(
                service = %self.service,
                mib = bytes as f64 / (1 << 20) as f64,
                ms = t0.elapsed().as_secs_f64() * 1e3,
                "shared memory pre-faulted"
            ),
            Err(e) => {
                tracing::warn!(error = %e, "shared memory not pre-faulted: first frames fault it in")
            }
        }
    }

    /// Copies `header` and `data` into a new sample and sends it (tests, small payloads).
    pub fn publish_copy(&self, header: &H, data: &[T]) -> Result<usize, PublishError> {
        let mut loan = self.loan(data.len())?;
        *loan.header_mut() = *header;
        loan.payload_mut().copy_from_slice(data);
        loan.send()
    }
}

impl<T: Pod, H: Pod> Debug for SliceLoan<'_, T, H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SliceLoan")
            .field("service", &self.owner.service)
            .field("len", &self.sample.payload().len())
            .finish()
    }
}

impl<T: Pod, H: Pod> SliceLoan<'_, T, H> {
    /// The user header (holds stale bytes until written).
    pub fn header_mut(&mut self) -> &mut H {
        self.sample.user_header_mut()
    }

    /// The payload as initialised elements (stale data from an earlier sample until written).
    pub fn payload_mut(&mut self) -> &mut [T] {
        let uninit = self.sample.payload_mut();
        let len = uninit.len();
        let ptr = uninit.as_mut_ptr().cast::<T>();
        // SAFETY: `T: Pod`, every bit pattern is a valid `T`, and the loaned chunk lies in mapped
        // shared memory that always holds defined bytes (zeroed at creation or written by an
        // earlier sample); `MaybeUninit<T>` has the layout of `T`; the borrow of `self` keeps the
        // chunk exclusively ours for the lifetime of the returned slice.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }

    /// The payload as `MaybeUninit` (for producers such as `RadFft::process` that write every
    /// element).
    pub fn payload_uninit_mut(&mut self) -> &mut [MaybeUninit<T>] {
        self.sample.payload_mut()
    }

    /// Header and payload at once.
    pub fn parts_mut(&mut self) -> (&mut H, &mut [T]) {
        let uninit = self.sample.payload_mut();
        let len = uninit.len();
        let ptr = uninit.as_mut_ptr().cast::<T>();
        // SAFETY: as in `payload_mut`; the header and the payload are disjoint regions of the
        // chunk, so handing out both mutable borrows at once does not alias.
        let payload = unsafe { std::slice::from_raw_parts_mut(ptr, len) };
        (self.sample.user_header_mut(), payload)
    }

    /// Sends the sample and wakes the consumers. Returns the number of subscribers reached.
    pub fn send(self) -> Result<usize, PublishError> {
        // SAFETY: `T: Pod` and the chunk holds defined bytes (see `payload_mut`), so every
        // element is an initialised `T` whether or not the producer wrote it.
        let sample = unsafe { self.sample.assume_init() };
        let n = sample.send().map_err(|e| PublishError::Send {
            service: self.owner.service.clone(),
            reason: format!("{e:?}"),
        })?;
        self.owner.waker.notify();
        Ok(n)
    }
}

/// Subscriber of a `[T]` slice service with user header `H`.
#[derive(Debug)]
pub struct SliceSubscriber<T: Pod, H: Pod> {
    service: String,
    subscriber: Subscriber<ipc::Service, [T], H>,
}

/// A received slice sample (released on drop).
#[derive(Debug)]
pub struct SliceSample<T: Pod, H: Pod>(Sample<ipc::Service, [T], H>);

impl<T: Pod, H: Pod> SliceSample<T, H> {
    /// The user header.
    pub fn header(&self) -> &H {
        self.0.user_header()
    }

    /// The payload.
    pub fn payload(&self) -> &[T] {
        self.0.payload()
    }
}

impl<T: Pod, H: Pod> SliceSubscriber<T, H> {
    /// Opens `service` with `sizing` and a subscriber on it.
    pub fn open(node: &IpcNode, service: &str, sizing: &ServiceSizing) -> Result<Self, OpenError> {
        let (full, factory, sizing) = open_pubsub!(node, service, sizing, [T], H)?;
        let subscriber = retry_open(|| {
            factory
                .subscriber_builder()
                .buffer_size(sizing.subscriber_max_buffer_size)
                .create()
        })
        .map_err(|e| OpenError::Port {
            port: "subscriber",
            service: full.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok(Self {
            service: full,
            subscriber,
        })
    }

    /// Full service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Takes the oldest queued sample, if any (non-blocking).
    pub fn receive(&self) -> Result<Option<SliceSample<T, H>>, ReceiveError> {
        self.subscriber
            .receive()
            .map(|s| s.map(SliceSample))
            .map_err(|e| ReceiveError {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })
    }
}

/// Publisher of one fixed-size value `T` (detections, calibration, tracks).
#[derive(Debug)]
pub struct ValuePublisher<T: Pod> {
    service: String,
    publisher: Publisher<ipc::Service, T, ()>,
    waker: Waker,
}

/// A loaned value sample, zero-filled (for the rcmot types all-zero is the empty value).
pub struct ValueLoan<'p, T: Pod> {
    owner: &'p ValuePublisher<T>,
    sample: SampleMutUninit<ipc::Service, MaybeUninit<T>, ()>,
}

impl<T: Pod> ValuePublisher<T> {
    /// Opens `service` with `sizing` and a publisher on it.
    pub fn open(node: &IpcNode, service: &str, sizing: &ServiceSizing) -> Result<Self, OpenError> {
        let (full, factory, sizing) = open_pubsub!(node, service, sizing, T, ())?;
        let publisher = retry_open(|| {
            factory
                .publisher_builder()
                .max_loaned_samples(sizing.max_loaned_samples)
                .create()
        })
        .map_err(|e| OpenError::Port {
            port: "publisher",
            service: full.clone(),
            reason: format!("{e:?}"),
        })?;
        let waker = Waker::open(node, service)?;
        Ok(Self {
            service: full,
            publisher,
            waker,
        })
    }

    /// Full service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Connects subscribers that joined since the last send and delivers the history to them
    /// (iceoryx2 does this implicitly on send; a rarely-sending publisher such as the
    /// calibration calls this once per loop iteration). Failures are logged at debug level.
    pub fn update_connections(&self) {
        if let Err(e) = self.publisher.update_connections() {
            tracing::debug!(service = %self.service, error = ?e, "update_connections failed");
        }
    }

    /// Loans a zero-filled sample to build the value in place (never on the stack).
    pub fn loan(&self) -> Result<ValueLoan<'_, T>, PublishError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| PublishError::Loan {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })?;
        let p = sample.payload_mut().as_mut_ptr();
        // SAFETY: `p` points to the loaned, exclusively owned payload of one `T`; writing zero
        // bytes is valid for any memory and yields a valid `T` because `T: Pod`.
        unsafe { std::ptr::write_bytes(p, 0, 1) };
        Ok(ValueLoan {
            owner: self,
            sample,
        })
    }

    /// Copies `value` into a sample and sends it.
    pub fn publish_copy(&self, value: &T) -> Result<usize, PublishError> {
        let mut loan = self.loan()?;
        *loan.payload_mut() = *value;
        loan.send()
    }
}

impl<T: Pod> Debug for ValueLoan<'_, T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ValueLoan")
            .field("service", &self.owner.service)
            .finish()
    }
}

impl<T: Pod> ValueLoan<'_, T> {
    /// The value to fill in place.
    pub fn payload_mut(&mut self) -> &mut T {
        let p = self.sample.payload_mut();
        // SAFETY: the payload was zero-filled in `loan`, which is a valid `T` (`T: Pod`).
        unsafe { p.assume_init_mut() }
    }

    /// Sends the sample and wakes the consumers. Returns the number of subscribers reached.
    pub fn send(self) -> Result<usize, PublishError> {
        // SAFETY: zero-filled at loan, so initialised (`T: Pod`).
        let sample = unsafe { self.sample.assume_init() };
        let n = sample.send().map_err(|e| PublishError::Send {
            service: self.owner.service.clone(),
            reason: format!("{e:?}"),
        })?;
        self.owner.waker.notify();
        Ok(n)
    }
}

/// Subscriber of a fixed-size value service.
#[derive(Debug)]
pub struct ValueSubscriber<T: Pod> {
    service: String,
    subscriber: Subscriber<ipc::Service, T, ()>,
}

/// A received value sample (released on drop); derefs to `T`.
#[derive(Debug)]
pub struct ValueSample<T: Pod>(Sample<ipc::Service, T, ()>);

impl<T: Pod> std::ops::Deref for ValueSample<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0.payload()
    }
}

impl<T: Pod> ValueSubscriber<T> {
    /// Opens `service` with `sizing` and a subscriber on it; with a history size > 0 the
    /// subscriber receives the latest published values at once.
    pub fn open(node: &IpcNode, service: &str, sizing: &ServiceSizing) -> Result<Self, OpenError> {
        let (full, factory, sizing) = open_pubsub!(node, service, sizing, T, ())?;
        let subscriber = retry_open(|| {
            factory
                .subscriber_builder()
                .buffer_size(sizing.subscriber_max_buffer_size)
                .history_request(sizing.history_size)
                .create()
        })
        .map_err(|e| OpenError::Port {
            port: "subscriber",
            service: full.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok(Self {
            service: full,
            subscriber,
        })
    }

    /// Full service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Takes the oldest queued sample, if any (non-blocking).
    pub fn receive(&self) -> Result<Option<ValueSample<T>>, ReceiveError> {
        self.subscriber
            .receive()
            .map(|s| s.map(ValueSample))
            .map_err(|e| ReceiveError {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wake_grouping_and_event_ids() {
        assert_eq!(
            wake_service(names::RADAR_DETECTIONS),
            wake_service(names::CALIBRATION)
        );
        assert_eq!(wake_service(names::CAMERA_DETECTIONS), "wake/detections");
        assert_ne!(wake_service(names::ADC), wake_service(names::RAD));
        assert_eq!(wake_service(names::TRACKS_FUSION), "wake/tracks");
        assert_eq!(wake_service("bench/rad"), "wake/bench/rad");
        let mut ids: Vec<usize> = names::ALL.iter().map(|n| event_id_of(n)).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), names::ALL.len());
        assert!(ids.iter().all(|&i| i <= EVENT_ID_MAX));
        let w = Woken(1 << event_id_of(names::CAMERA_DETECTIONS));
        assert!(w.contains(names::CAMERA_DETECTIONS));
        assert!(!w.contains(names::RADAR_DETECTIONS));
        assert!(Woken::default().is_empty());
    }
}
