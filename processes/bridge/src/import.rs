//! The iceoryx2 side of an importing bridge: every message of a remote rig decoded straight
//! into a loaned sample of the same local service (`tracks/fusion`, ...), so local consumers
//! read it as if the rig's pipeline ran on this host. A message of another type or version is
//! refused (counted, logged once per channel with both versions).

use hdrhistogram::Histogram;
use rcmot_ipc::{IpcNode, OpenError, ValuePublisher};
use rcmot_net::Channel;
use rcmot_net::wire::{self, WireError, WireType};
use shm_types::{Calibration, CameraDetections, RadarDetections, ServiceSizing, Tracks, wall_ns};

trait Port {
    fn channel(&self) -> Channel;
    /// Decodes `bytes` into a loan and sends it; returns the newest stage stamp of the frame
    /// (sender's monotonic clock) and the sender's clock offset.
    fn publish(&self, bytes: &[u8]) -> Result<(u64, i64), ImportError>;
}

/// Errors of importing one message.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The message was refused.
    #[error("{channel}: {source}")]
    Wire {
        /// Channel.
        channel: &'static str,
        /// Why.
        source: WireError,
    },
    /// The local service refused.
    #[error(transparent)]
    Publish(#[from] rcmot_ipc::PublishError),
}

struct ValuePort<T: WireType> {
    channel: Channel,
    publisher: ValuePublisher<T>,
}

impl<T: WireType> Port for ValuePort<T> {
    fn channel(&self) -> Channel {
        self.channel
    }

    fn publish(&self, bytes: &[u8]) -> Result<(u64, i64), ImportError> {
        let mut loan = self.publisher.loan()?;
        let env = wire::decode(bytes, loan.payload_mut()).map_err(|source| ImportError::Wire {
            channel: self.channel.name(),
            source,
        })?;
        let newest = loan
            .payload_mut()
            .frame()
            .stage_publish_ns
            .iter()
            .copied()
            .max()
            .unwrap_or(0);
        loan.send()?;
        Ok((newest, env.clock_offset_ns))
    }
}

fn port<T: WireType>(
    node: &IpcNode,
    channel: Channel,
    sizing: &ServiceSizing,
) -> Result<Box<dyn Port>, OpenError> {
    Ok(Box::new(ValuePort::<T> {
        channel,
        publisher: ValuePublisher::open(node, channel.name(), sizing)?,
    }))
}

/// The iceoryx2 side of an importing bridge.
pub struct ImportSide {
    ports: Vec<Box<dyn Port>>,
    refused_logged: Vec<Channel>,
    /// Messages published locally.
    pub published: u64,
    /// Messages refused (wrong type/version, truncated).
    pub refused: u64,
    /// Local publish failures.
    pub errors: u64,
    /// Rig tracks published → published here (ms resolution; needs synchronised clocks).
    pub hop: Histogram<u64>,
}

impl std::fmt::Debug for ImportSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImportSide")
            .field("published", &self.published)
            .field("refused", &self.refused)
            .finish_non_exhaustive()
    }
}

impl ImportSide {
    /// Opens a publisher for every channel but `health`.
    pub fn open(node: &IpcNode, channels: &[Channel]) -> Result<Self, OpenError> {
        let mut ports = Vec::new();
        for &ch in channels {
            let sizing = ServiceSizing::for_service(ch.name());
            ports.push(match ch {
                Channel::TracksFusion | Channel::TracksRadar | Channel::TracksCamera => {
                    port::<Tracks>(node, ch, &sizing)?
                }
                Channel::RadarDetections => port::<RadarDetections>(node, ch, &sizing)?,
                Channel::CameraDetections => port::<CameraDetections>(node, ch, &sizing)?,
                Channel::Calibration => port::<Calibration>(node, ch, &sizing)?,
                Channel::Health => continue,
            });
        }
        Ok(Self {
            ports,
            refused_logged: Vec::new(),
            published: 0,
            refused: 0,
            errors: 0,
            hop: Histogram::new_with_bounds(1, rcmot_ipc::HIST_MAX_NS, 3)
                .expect("static histogram bounds are valid"),
        })
    }

    /// Publishes one message of `channel` locally; refusals and failures are counted and
    /// logged (a refusal once per channel at warn, with both versions).
    pub fn publish(&mut self, channel: Channel, bytes: &[u8]) {
        let Some(port) = self.ports.iter().find(|p| p.channel() == channel) else {
            return;
        };
        match port.publish(bytes) {
            Ok((newest, offset)) => {
                self.published += 1;
                if newest > 0 {
                    let sent_wall = newest.saturating_add_signed(offset);
                    let _ = self.hop.record(wall_ns().saturating_sub(sent_wall).max(1));
                }
            }
            Err(ImportError::Wire {
                channel: name,
                source,
            }) => {
                self.refused += 1;
                if !self.refused_logged.contains(&channel) {
                    self.refused_logged.push(channel);
                    tracing::warn!(channel = name, "refused: {source}");
                } else {
                    tracing::debug!(channel = name, "refused: {source}");
                }
            }
            Err(e) => {
                self.errors += 1;
                tracing::warn!(error = %e, "publishing an imported sample failed");
            }
        }
    }
}
