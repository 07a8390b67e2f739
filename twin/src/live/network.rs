//! The live monitor's network side: client events → the frame's clock and drones
//! ([`super::assemble`]) → the raw recording → the bounded backlog of frames waiting for the
//! twin; the reference datagrams mapped onto twin time.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use quadtwin_ingest::Nanos;
use quadtwin_ingest::natnet::{ClientEvent, NatNetClient};

use super::assemble::FrameAssembler;
use super::recorder::RecorderThread;
use super::reference::ReferenceReceiver;
use super::{TAKE_BATCH, stall};
use crate::frames::Frame;

/// A frame waiting for the twin.
pub(super) struct Pending {
    pub(super) frame: Frame,
    /// When the client received its datagram, on our monotonic clock.
    pub(super) received: Instant,
    /// Motive's own latency (mid-exposure → transmit), s, when it sends it.
    pub(super) system_latency_s: Option<f64>,
}

/// The network side: client events → assembler → recorder → the bounded backlog of frames
/// waiting for the twin.
pub(super) struct Network {
    pub(super) assembler: FrameAssembler,
    pub(super) recorder: Option<RecorderThread>,
    pub(super) backlog: VecDeque<Pending>,
    pub(super) capacity: usize,
    /// Frames dropped because the backlog was full.
    pub(super) dropped: u64,
    /// The "stream stalled" alert.
    pub(super) stall: stall::StallWatch,
    /// Stall alerts and recoveries not yet given to the sinks (text, whether an alert).
    pub(super) stall_notes: Vec<(String, bool)>,
    /// The live reference stream (`--reference-udp`), and its samples mapped to twin time
    /// and recorded, waiting for the twin.
    pub(super) reference: Option<ReferenceReceiver>,
    pub(super) reference_ready: VecDeque<(Nanos, nalgebra::Vector2<f64>)>,
    /// Twin time of the last frame taken.
    pub(super) last_frame: Nanos,
}

impl Network {
    /// Takes one client event: a frame is assembled, recorded and queued (or dropped, counted,
    /// when `capacity` frames already wait); the others become lines for the terminal.
    /// `now_ns` is the client's clock now (`NatNetClient::now_ns`).
    pub(super) fn take(
        &mut self,
        event: ClientEvent,
        now_ns: u64,
        notes: &mut Vec<String>,
    ) -> crate::error::Result<()> {
        match event {
            ClientEvent::Frame(frame) => {
                // Receipt as the client stamped it, on our monotonic clock.
                let waited = now_ns.saturating_sub(frame.received_ns);
                let now = Instant::now();
                let received = now.checked_sub(Duration::from_nanos(waited)).unwrap_or(now);
                if let Some(resumed) = self.stall.frame(now) {
                    notes.push(resumed.clone());
                    self.stall_notes.push((resumed, false));
                }
                let wall = Nanos(frame.received_ns);
                let Some(assembled) = self.assembler.accept(&frame, wall) else {
                    return Ok(());
                };
                self.last_frame = assembled.time;
                let system_latency_s = frame.latency_s;
                if let Some(r) = self.recorder.as_mut() {
                    r.write(frame, assembled.time, wall)?;
                }
                // The reference samples sent before this frame, recorded right after its poses.
                self.take_reference(now_ns)?;
                if self.backlog.len() >= self.capacity {
                    self.dropped += 1;
                } else {
                    self.backlog.push_back(Pending {
                        frame: assembled,
                        received,
                        system_latency_s,
                    });
                }
            }
            ClientEvent::Connected { server_info } => {
                let v = server_info.app_version;
                notes.push(format!(
                    "connected: {} {}.{}.{}, NatNet {}",
                    quadtwin_ingest::natnet::printable(&server_info.app_name),
                    v[0],
                    v[1],
                    v[2],
                    server_info.bitstream()
                ));
            }
            ClientEvent::ModelsUpdated { names } => {
                let names = quadtwin_ingest::natnet::printable(&names.join(", "));
                notes.push(format!("rigid bodies: {names}"));
            }
            ClientEvent::Disconnected => notes.push("server silent: reconnecting".to_owned()),
        }
        Ok(())
    }

    /// Takes every event that is ready now, without waiting. Outside tokio's cooperative
    /// budget: while frames keep the twin busy the loop does not yield to the runtime, and an
    /// exhausted budget would make the socket look empty, leaving the datagrams to overflow
    /// the kernel's buffer uncounted instead of being taken and dropped, counted, here.
    pub(super) fn take_ready(
        &mut self,
        client: &mut NatNetClient,
        notes: &mut Vec<String>,
    ) -> crate::error::Result<()> {
        // Bounded, so that a flood faster than this side can take it still leaves the twin
        // (and the stop check) their turn; the rest waits in the socket's buffer.
        for _ in 0..TAKE_BATCH {
            let Some(event) = ready_now(tokio::task::unconstrained(client.next_event())) else {
                break;
            };
            self.take(event?, client.now_ns(), notes)?;
        }
        Ok(())
    }

    /// Takes the reference datagrams received so far: those that can be mapped to twin time
    /// are recorded and wait for the twin in `reference_ready`.
    pub(super) fn take_reference(&mut self, now_ns: u64) -> crate::error::Result<()> {
        let Some(r) = self.reference.as_mut() else {
            return Ok(());
        };
        r.take_ready();
        let assembler = &self.assembler;
        let recorder = &mut self.recorder;
        let ready = &mut self.reference_ready;
        r.drain(
            self.last_frame,
            |mocap| assembler.mocap_to_twin(mocap),
            |time, position_m| {
                if let Some(rec) = recorder.as_mut() {
                    rec.write_reference(time, Nanos(now_ns), nalgebra::Point3::from(position_m))?;
                }
                ready.push_back((time, position_m.xy()));
                Ok(())
            },
        )
    }

    pub(super) fn counts_text(&self) -> String {
        let a = self.assembler.counts();
        format!(
            "dropped {} late {} gaps {}",
            self.dropped, a.late_frames, a.frame_number_gaps
        )
    }
}

/// Polls `future` once: its output if it is ready now, `None` if it would wait (it is then
/// dropped, which the NatNet client's `next_event` allows: it is cancel-safe).
fn ready_now<F: std::future::Future>(future: F) -> Option<F::Output> {
    let mut future = std::pin::pin!(future);
    let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
    match future.as_mut().poll(&mut cx) {
        std::task::Poll::Ready(output) => Some(output),
        std::task::Poll::Pending => None,
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, UnitQuaternion};
    use quadtwin_ingest::natnet::{LiveFrame, LivePose};

    use super::*;
    use crate::frames::DroneIndex;

    fn frame(number: i32) -> ClientEvent {
        ClientEvent::Frame(LiveFrame {
            frame_number: number,
            received_ns: 1_000_000_000 + u64::from(number.unsigned_abs()) * 4_000_000,
            server_timestamp_s: f64::from(number) * 0.004,
            latency_s: None,
            bodies: vec![LivePose {
                name: "uav1".to_owned(),
                id: 1,
                pose: quadtwin_model::MeasuredPose::new(
                    Point3::new(0.0, 0.0, 1.0),
                    UnitQuaternion::identity(),
                ),
                mean_error_m: 0.0,
                tracking_valid: true,
            }],
        })
    }

    #[test]
    fn frames_beyond_the_backlog_are_dropped_and_counted_the_first_wait_in_order() {
        let mut network = Network {
            assembler: FrameAssembler::new(DroneIndex::new(vec!["uav1".to_owned()], None)),
            recorder: None,
            backlog: VecDeque::new(),
            capacity: 3,
            dropped: 0,
            stall: stall::StallWatch::new(0.5),
            stall_notes: Vec::new(),
            reference: None,
            reference_ready: VecDeque::new(),
            last_frame: Nanos(0),
        };
        let mut notes = Vec::new();
        for k in 1..=5 {
            network.take(frame(k), 2_000_000_000, &mut notes).unwrap();
        }
        assert_eq!(network.backlog.len(), 3);
        assert_eq!(network.dropped, 2);
        let times: Vec<u64> = network.backlog.iter().map(|p| p.frame.time.0).collect();
        assert!(
            times.windows(2).all(|w| w[1] - w[0] == 4_000_000),
            "{times:?}"
        );
        assert_eq!(network.counts_text(), "dropped 2 late 0 gaps 0");
        // Taking one makes room for one.
        network.backlog.pop_front();
        network.take(frame(6), 2_000_000_000, &mut notes).unwrap();
        assert_eq!((network.backlog.len(), network.dropped), (3, 2));
        network
            .take(ClientEvent::Disconnected, 0, &mut notes)
            .unwrap();
        assert_eq!(notes, ["server silent: reconnecting"]);
        // A dropped frame was assembled (and recorded) first: counted once, as dropped, not
        // as a gap in the stream.
        let counts = network.assembler.counts();
        assert_eq!((counts.frames_in, counts.frame_number_gaps), (6, 0));
    }

    #[test]
    fn a_future_that_is_ready_now_gives_its_output_and_one_that_waits_gives_none() {
        assert_eq!(ready_now(async { 7 }), Some(7));
        assert_eq!(ready_now(std::future::pending::<u8>()), None);
    }
}
