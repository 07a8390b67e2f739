//! `quadtwin live --reference-udp ADDR`: the reference r(t) a ground station publishes, one
//! datagram per sample ([`quadtwin_ingest::reference_stream`] has the layout and the checks),
//! received on a UDP socket of its own and fed to the twin as a recorded reference channel is
//! in a replay.
//!
//! Time: a sample on the mocap clock is mapped to twin time as the frames are
//! ([`super::assemble`]); one on Unix time is used as it is (the twin's clock is the wall clock
//! at the first frame, following Motive's clock). Samples wait (at most
//! [`MAX_WAITING_SAMPLES`], the oldest dropped and counted) until they can be mapped, i.e. until
//! the first frame, and those later than the last frame taken wait for their frame. The socket
//! is read after each frame is taken from the NatNet client, and the samples up to its time are
//! recorded then (right after that frame's poses, so that the raw recording keeps them in time
//! order) and handed to the twin before it processes the frame: a sender
//! that publishes r(t) before the frame of time t (the emulator does) gives the live twin the
//! samples a replay of the raw recording gives it.

use std::collections::VecDeque;
use std::net::SocketAddr;

use nalgebra::Vector3;
use quadtwin_ingest::Nanos;
use quadtwin_ingest::reference_stream::{
    ReferenceClock, ReferenceDatagram, ReferenceStream, ReferenceStreamCounts,
};
use serde::Serialize;

use crate::error::Context as _;
use crate::twin_config::TwinConfig;

/// What the live monitor takes its reference from, checked against the config: the stream's
/// address and the causal fit window when the config names a channel and `--reference-udp`
/// gives one; `None` for an analytic reference. An error that says what to do for a channel
/// without a stream or a stream without a channel.
pub fn live_reference(
    config: &TwinConfig,
    reference_udp: Option<SocketAddr>,
) -> Result<Option<(SocketAddr, f64)>, crate::TwinError> {
    let stream = match (&config.reference_channel, reference_udp) {
        (Some(channel), Some(address)) => Some((address, channel.window_s)),
        (Some(channel), None) => {
            return Err(crate::TwinError::Config {
                origin: config.origin.clone(),
                reason: format!(
                    "reference.kind = \"channel\" (topic {}) needs the reference live: start \
                     quadtwin live with --reference-udp IP:PORT and publish r(t) there (see \
                     the README's \"Live reference stream\"), or use an analytic reference kind",
                    channel.topic
                ),
            });
        }
        (None, Some(address)) => {
            return Err(crate::TwinError::option(
                "--reference-udp",
                address,
                &format!(
                    "{} has an analytic reference; set reference.kind = \"channel\" in the \
                     config to take r(t) from the stream",
                    config.origin
                ),
            ));
        }
        (None, None) => None,
    };
    Ok(stream)
}

/// Samples that may wait for the first frame before the oldest is dropped.
pub const MAX_WAITING_SAMPLES: usize = 4096;

/// Datagrams taken at most per call, so that a flood leaves the twin its turn.
const TAKE_BATCH: usize = 256;

/// What the reference stream received, for the live report.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReferenceStreamReport {
    /// The address the stream was received on.
    pub address: String,
    /// Accepted and skipped datagrams (by reason).
    #[serde(flatten)]
    pub counts: ReferenceStreamCounts,
    /// Samples dropped while waiting for the first frame.
    pub dropped_waiting: u64,
    /// Samples handed to the twin.
    pub samples_used: u64,
}

/// The socket side of the reference stream.
pub struct ReferenceReceiver {
    socket: tokio::net::UdpSocket,
    stream: ReferenceStream,
    waiting: VecDeque<ReferenceDatagram>,
    buf: Vec<u8>,
    report: ReferenceStreamReport,
}

impl ReferenceReceiver {
    /// Binds `address` (inside a tokio runtime).
    pub async fn bind(address: SocketAddr) -> crate::error::Result<Self> {
        let socket = tokio::net::UdpSocket::bind(address)
            .await
            .with_context(|| format!("binding the reference stream's socket {address}"))?;
        let address = socket.local_addr()?.to_string();
        Ok(Self {
            socket,
            stream: ReferenceStream::new(),
            waiting: VecDeque::new(),
            // Larger than a datagram, so that an oversized one is seen (and skipped) as such.
            buf: vec![0; 2048],
            report: ReferenceStreamReport {
                address,
                ..Default::default()
            },
        })
    }

    /// Completes when a datagram can be read.
    pub async fn readable(&self) {
        let _ = self.socket.readable().await;
    }

    /// Takes the datagrams ready now, without waiting; the accepted ones wait for
    /// [`Self::drain`].
    pub fn take_ready(&mut self) {
        for _ in 0..TAKE_BATCH {
            let n = match self.socket.try_recv_from(&mut self.buf) {
                Ok((n, _)) => n,
                // WouldBlock: nothing more now; another error (an ICMP report) ends this turn.
                Err(_) => break,
            };
            if let Some(sample) = self.stream.accept(&self.buf[..n]) {
                if self.waiting.len() >= MAX_WAITING_SAMPLES {
                    self.waiting.pop_front();
                    self.report.dropped_waiting += 1;
                }
                self.waiting.push_back(sample);
            }
        }
    }

    /// Hands every waiting sample that `mocap_to_twin` can map (mocap-clock samples; Unix
    /// ones always) to a twin time not after `up_to` (the last frame's) to
    /// `use_sample(twin time, r)`, in order; later ones wait for their frame.
    pub fn drain(
        &mut self,
        up_to: Nanos,
        mocap_to_twin: impl Fn(Nanos) -> Option<Nanos>,
        mut use_sample: impl FnMut(Nanos, Vector3<f64>) -> crate::error::Result<()>,
    ) -> crate::error::Result<()> {
        while let Some(sample) = self.waiting.front() {
            let time = match sample.clock {
                ReferenceClock::Unix => Some(Nanos(sample.time_ns)),
                ReferenceClock::Mocap => mocap_to_twin(Nanos(sample.time_ns)),
            };
            let Some(time) = time.filter(|&t| t <= up_to) else {
                break;
            };
            let position_m = sample.position_m;
            self.waiting.pop_front();
            self.report.samples_used += 1;
            use_sample(time, position_m)?;
        }
        Ok(())
    }

    /// What was received so far.
    pub fn report(&self) -> ReferenceStreamReport {
        ReferenceStreamReport {
            counts: self.stream.counts().clone(),
            ..self.report.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use quadtwin_ingest::reference_stream::encode;

    use super::*;

    #[test]
    fn samples_wait_for_the_clock_mapping_and_bad_datagrams_are_counted() {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        runtime.block_on(async {
            let mut rx = ReferenceReceiver::bind("127.0.0.1:0".parse().unwrap())
                .await
                .unwrap();
            let to: SocketAddr = rx.report().address.parse().unwrap();
            let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            for k in 0..3u64 {
                let d = ReferenceDatagram {
                    clock: ReferenceClock::Mocap,
                    time_ns: 1_000 + k,
                    position_m: Vector3::new(k as f64, 0.0, 1.0),
                };
                tx.send_to(&encode(&d), to).unwrap();
            }
            tx.send_to(b"not a reference", to).unwrap();
            tokio::time::timeout(std::time::Duration::from_secs(5), rx.readable())
                .await
                .unwrap();
            std::thread::sleep(std::time::Duration::from_millis(50));
            rx.take_ready();
            let mut used = Vec::new();
            // No mapping yet (no frame): everything waits.
            rx.drain(
                Nanos(u64::MAX),
                |_| None,
                |t, _| {
                    used.push(t.0);
                    Ok(())
                },
            )
            .unwrap();
            assert!(used.is_empty());
            let mut xs = Vec::new();
            // Samples after the last frame wait for it.
            rx.drain(
                Nanos(1_005),
                |t| Some(Nanos(t.0 + 5)),
                |t, _| {
                    used.push(t.0);
                    Ok(())
                },
            )
            .unwrap();
            assert_eq!(used, [1_005]);
            used.clear();
            rx.drain(
                Nanos(u64::MAX),
                |t| Some(Nanos(t.0 + 5)),
                |t, r| {
                    used.push(t.0);
                    xs.push(r.x);
                    Ok(())
                },
            )
            .unwrap();
            assert_eq!(used, [1_006, 1_007]);
            assert_eq!(xs, [1.0, 2.0]);
            let report = rx.report();
            assert_eq!(report.counts.accepted, 3);
            assert_eq!(report.counts.skipped.get("wrong-size"), Some(&1));
            assert_eq!(report.samples_used, 3);
        });
    }
}
