//! iceoryx2 plumbing shared by every rcmot process: node, sized services, event-based waits,
//! frame accounting, latency histograms and telemetry.
//!
//! - [`IpcNode`]: a node in a namespace (`--namespace` / `RCMOT_NAMESPACE`); all its files carry
//!   the prefix `rcmot_<ns>_` ([`iceoryx_config`]); SIGINT/SIGTERM → [`IpcNode::shutdown_requested`].
//! - [`SlicePublisher`] / [`SliceSubscriber`] for `[T]` + header tensors (ADC, RAD, telemetry)
//!   loaned in place; [`ValuePublisher`] / [`ValueSubscriber`] for fixed-size values
//!   (detections, calibration, tracks), built in place in a zero-filled loan. Every service is
//!   opened with its explicit [`shm_types::ServiceSizing`].
//! - [`Inbox`]: one Listener per consumer on the shared *wake service* of its inputs
//!   ([`wake_service`]); publishers notify it after each send. No busy polling, no WaitSet.
//! - [`StageCounters`], [`SeqTracker`], [`InputPort`] (per-input bookkeeping: counters, gaps,
//!   hop histogram), [`LatencySet`] and [`TelemetryPublisher`] / [`TelemetrySubscriber`] /
//!   [`decode_telemetry`] for the supervisor.
//! - [`SlicePublisher::prefault`] ([`prefault`]): a publisher's data segment made resident at
//!   start-up, so no frame pays first-touch page faults.
//! - [`CommonArgs`], [`init_tracing`], [`ProcessContext`] for the process mains, and the node
//!   runtime every process main calls ([`runtime`]: the [`runtime::Source`] and
//!   [`runtime::Stage`] traits, their runners, pacing, lockstep).
//! - [`SizingOverrides`] (`RCMOT_SERVICE_SIZING`: a pipeline file's `[services.*]` sizing, applied
//!   by every node to every service it opens) and [`lock_memory`] (`RCMOT_MLOCKALL=1`, done by
//!   [`ProcessContext::start`]).
//!
//! ```no_run
//! use rcmot_ipc::{IpcNode, Inbox, SlicePublisher, SliceSubscriber};
//! use shm_types::{AdcHeader, CI16, ServiceSizing, service_names as names};
//! use std::time::Duration;
//!
//! let node = IpcNode::new("example", "doc").unwrap();
//! let publisher: SlicePublisher<CI16, AdcHeader> =
//!     SlicePublisher::open(&node, names::ADC, &ServiceSizing::ADC, 1024).unwrap();
//! let subscriber: SliceSubscriber<CI16, AdcHeader> =
//!     SliceSubscriber::open(&node, names::ADC, &ServiceSizing::ADC).unwrap();
//! let inbox = Inbox::open(&node, &[names::ADC]).unwrap();
//!
//! let mut loan = publisher.loan(1024).unwrap();
//! let (header, payload) = loan.parts_mut();
//! *header = AdcHeader { num_chirps: 1, num_rx: 1, num_samples: 1024, ..Default::default() };
//! payload.fill(CI16 { re: 1, im: -1 });
//! loan.send().unwrap();
//!
//! let woken = inbox.wait(Duration::from_millis(100)).unwrap();
//! assert!(woken.contains(names::ADC));
//! let sample = subscriber.receive().unwrap().unwrap();
//! assert_eq!(sample.payload()[1023], CI16 { re: 1, im: -1 });
//! ```

#![warn(missing_docs)]

pub mod latency;
pub mod node;
pub mod prefault;
pub mod process;
pub mod runtime;
pub mod service;
pub mod sizing;
pub mod stale;
pub mod stats;
pub mod telemetry;

pub use latency::{HIST_MAX_NS, HIST_SIGFIG, LatencyId, LatencySet};
pub use node::{
    GROUP_ACCESS_ENV, IPC_ROOT_ENV, IpcNode, NodeError, ensure_private_root, evict_foreign_files,
    file_prefix, group_access, iceoryx_config, ipc_root_dir, namespace_leftovers,
    remove_namespace_segment, set_group_access, validate_namespace,
};
pub use process::{
    CommonArgs, PinError, ProcessContext, START_GENERATION_ENV, StartError, error_chain,
    init_tracing, pin_to_core, start_generation,
};
pub use service::{
    Inbox, InboxSet, OpenError, Pod, PublishError, ReceiveError, SliceLoan, SlicePublisher,
    SliceSample, SliceSubscriber, ValueLoan, ValuePublisher, ValueSample, ValueSubscriber,
    WaitError, Waker, Woken, event_id_of, wake_service,
};
pub use sizing::{
    MLOCKALL_ENV, SERVICE_SIZING_ENV, SizingEnvError, SizingOverrides, SizingPatch, lock_memory,
    mlockall_requested,
};
pub use stale::{CleanupReport, cleanup_dead_nodes, remove_stale_service_configs};
pub use stats::{InputPort, SeqTracker, StageCounters};
pub use telemetry::{TelemetryPublisher, TelemetryReport, TelemetrySubscriber, decode_telemetry};
