//! Which messages become poses: each message decoded by its channel's schema, checked (finite,
//! unit quaternion, the body's clock), named, converted to the Z-up world and put in time
//! order — or skipped, counted in the report with why.

use std::borrow::Cow;
use std::sync::Arc;

use mcap::records::MessageHeader;
use nalgebra::UnitQuaternion;
use quadtwin_model::MeasuredPose;

use super::channels::{LastBody, NamedBody, channel_schema};
use super::{
    CLOCK_GAP_NS, Core, MAX_BODIES, NORM_ROUND_OFF, OnboardMessage, PoseMessage,
    QUATERNION_NORM_TOLERANCE, ReadItem, ReferenceMessage, TimeSource,
};
use crate::bag::Compression;
use crate::decode::attitude::{AttitudeSchema, AttitudeValue};
use crate::decode::reference::ReferenceSchema;
use crate::decode::{PoseRef, PoseSchema};
use crate::discovery::{PoseOrigin, body_name};
use crate::frame_convention::to_z_up;
use crate::onboard::OnboardChannel;
use crate::reorder::Admit;
use crate::report::{ClockJump, SkipReason, TopicReport};
use crate::time::Nanos;

/// What a channel's messages are decoded as (at most one is set).
struct Decoders {
    pose: Option<PoseSchema>,
    onboard: Option<(AttitudeSchema, OnboardChannel)>,
    reference: Option<ReferenceSchema>,
}

/// Where a message is: its topic, log time and file offset (for the report).
#[derive(Clone, Copy)]
struct At<'a> {
    topic: &'a Arc<str>,
    log_time: Nanos,
    offset: u64,
}

impl Core {
    pub(super) fn message(&mut self, header: &MessageHeader, data: &[u8], offset: u64) {
        self.report.messages_read += 1;
        let log_time = Nanos(header.log_time);
        self.message_seen(log_time);
        let Some(channel) = self.channels.get(&header.channel_id) else {
            let detail = format!("channel id {} was never declared", header.channel_id);
            self.skip(
                SkipReason::UnknownChannel,
                "",
                Some(log_time),
                offset,
                detail,
            );
            return;
        };
        let topic = channel.topic.clone();
        let decoders = Decoders {
            pose: channel.decoder,
            onboard: channel.onboard.clone(),
            reference: channel.reference,
        };
        // Looked up before inserting: no allocation per message for a known topic.
        match self.report.topics.get_mut(&*topic) {
            Some(topic_report) => topic_report.messages += 1,
            None => {
                self.report.topics.insert(
                    topic.to_string(),
                    TopicReport {
                        schema_name: channel.schema_name.clone(),
                        messages: 1,
                        ..TopicReport::default()
                    },
                );
            }
        }
        let at = At {
            topic: &topic,
            log_time,
            offset,
        };
        if let Some(data) = self.plain(data, &decoders, &at) {
            self.decode(header.channel_id, decoders, &data, &at);
        }
    }

    /// The message's bytes, decompressed if the bag compressed each message and the channel is
    /// decoded; `None` (counted) when they do not decompress.
    fn plain<'d>(
        &mut self,
        data: &'d [u8],
        decoders: &Decoders,
        at: &At<'_>,
    ) -> Option<Cow<'d, [u8]>> {
        let decoded_here =
            decoders.pose.is_some() || decoders.onboard.is_some() || decoders.reference.is_some();
        match self.options.message_compression {
            Compression::None => Some(Cow::Borrowed(data)),
            _ if !decoded_here => Some(Cow::Borrowed(data)),
            compression => match compression.decompress(data, self.options.max_record_bytes) {
                Ok(plain) => Some(Cow::Owned(plain)),
                Err(error) => {
                    let schema = channel_schema(
                        decoders.pose,
                        decoders.onboard.as_ref(),
                        decoders.reference,
                    );
                    self.decode_failed(schema, data, &error, at.topic, at.log_time, at.offset);
                    None
                }
            },
        }
    }

    /// Decodes one message by its channel's decoder and admits what it holds.
    fn decode(&mut self, channel_id: u16, decoders: Decoders, data: &[u8], at: &At<'_>) {
        let At {
            topic,
            log_time,
            offset,
        } = *at;
        if let Some(schema) = decoders.reference {
            match schema.decode(data) {
                Ok(sample) => self.admit_reference(topic, log_time, sample, offset),
                Err(error) => {
                    self.decode_failed(schema.schema_name(), data, &error, topic, log_time, offset);
                }
            }
            return;
        }
        if let Some((schema, onboard)) = decoders.onboard {
            match schema.decode(data) {
                Ok(sample) => self.admit_onboard(topic, onboard, log_time, sample, offset),
                Err(error) => {
                    self.decode_failed(schema.schema_name(), data, &error, topic, log_time, offset);
                }
            }
            return;
        }
        let Some(decoder) = decoders.pose else {
            if let Some(ignored) = self.report.ignored_channels.get_mut(&**topic) {
                ignored.messages += 1;
            }
            return;
        };
        match decoder.decode(data) {
            Ok(poses) => {
                for pose in &poses {
                    self.admit(channel_id, topic, log_time, pose.view(), offset);
                }
            }
            Err(error) => {
                self.decode_failed(decoder.schema_name(), data, &error, topic, log_time, offset);
            }
        }
    }

    /// Counts a message of `schema` that did not decode.
    pub(super) fn decode_failed(
        &mut self,
        schema: &str,
        data: &[u8],
        error: &dyn std::fmt::Display,
        topic: &str,
        log_time: Nanos,
        offset: u64,
    ) {
        let detail = format!("{schema} of {} bytes: {error}", data.len());
        if let Some(t) = self.report.topics.get_mut(topic) {
            t.decode_errors += 1;
            t.first_decode_error.get_or_insert_with(|| detail.clone());
        }
        self.skip(
            SkipReason::DecodeError,
            topic,
            Some(log_time),
            offset,
            detail,
        );
    }

    /// Validates, converts, names and time-checks one decoded pose, then buffers it.
    pub(super) fn admit(
        &mut self,
        channel_id: u16,
        topic: &Arc<str>,
        log_time: Nanos,
        pose: PoseRef<'_>,
        offset: u64,
    ) {
        self.report.poses_decoded += 1;
        if let Some(t) = self.report.topics.get_mut(&**topic) {
            t.poses_decoded += 1;
        }
        let skip = |core: &mut Self, reason, detail| {
            core.skip(reason, topic, Some(log_time), offset, detail);
        };
        let measured = match self.measured(&pose) {
            Ok(measured) => measured,
            Err((reason, detail)) => return skip(self, reason, detail),
        };
        let time = self.order_time(log_time, pose.stamp);
        let NamedBody {
            body,
            body_id,
            frame_id,
        } = match self.channel_body(channel_id, topic, &pose, time) {
            Ok(named) => named,
            Err(detail) => return skip(self, SkipReason::TooManyBodies, detail),
        };
        if let Err(detail) = self.body_clock(topic, &body, body_id, time, log_time, offset) {
            return skip(self, SkipReason::ClockJump, detail);
        }
        let message = PoseMessage {
            topic: topic.clone(),
            body,
            log_time,
            stamp: pose.stamp,
            frame_id,
            pose: measured,
        };
        self.buffer(
            time,
            body_id,
            ReadItem::Pose(message),
            topic,
            log_time,
            offset,
        );
    }

    /// The measured pose of a decoded one: finite, its quaternion of unit norm within
    /// [`QUATERNION_NORM_TOLERANCE`] (renormalised, counted past round-off), in the Z-up world;
    /// else why it is skipped.
    fn measured(&mut self, pose: &PoseRef<'_>) -> Result<MeasuredPose, (SkipReason, String)> {
        let p = pose.position_m;
        let q = pose.orientation;
        let finite = p.iter().chain(q.coords.iter()).all(|c| c.is_finite());
        if !finite {
            let detail = format!(
                "position ({}, {}, {}), quaternion (w {}, x {}, y {}, z {})",
                p.x, p.y, p.z, q.w, q.i, q.j, q.k
            );
            return Err((SkipReason::NanPose, detail));
        }
        let norm = q.norm();
        if norm == 0.0 || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            let detail = format!(
                "|q| = {norm} (w {}, x {}, y {}, z {}); accepted within {QUATERNION_NORM_TOLERANCE} of 1",
                q.w, q.i, q.j, q.k
            );
            return Err((SkipReason::NonUnitQuaternion, detail));
        }
        if (norm - 1.0).abs() > NORM_ROUND_OFF {
            self.report.renormalized_quaternions += 1;
        }
        let (position_in_world_m, world_from_body) =
            to_z_up(self.options.up_axis, p, UnitQuaternion::new_normalize(q));
        Ok(MeasuredPose::new(position_in_world_m, world_from_body))
    }

    /// The body of `pose` on channel `channel_id`: the channel's last one when the pose is named
    /// as its last pose was, else named afresh (and remembered); `Err` past [`MAX_BODIES`].
    fn channel_body(
        &mut self,
        channel_id: u16,
        topic: &str,
        pose: &PoseRef<'_>,
        time: Nanos,
    ) -> Result<NamedBody, String> {
        let last = self
            .channels
            .get(&channel_id)
            .and_then(|c| c.last_body.as_ref())
            .filter(|last| last.names(pose));
        if let Some(last) = last {
            return Ok(last.named.clone());
        }
        let named = self.name_body(topic, pose, time)?;
        if let Some(channel) = self.channels.get_mut(&channel_id) {
            channel.last_body = Some(LastBody {
                name: pose.name.map(str::to_owned),
                array_index: pose.array_index,
                named: named.clone(),
            });
        }
        Ok(named)
    }

    /// Moves the body's own clock to `time`, reporting a jump back by more than the reorder
    /// window or forward by more than [`CLOCK_GAP_NS`]; `Err` (the pose is skipped) for a jump
    /// back.
    fn body_clock(
        &mut self,
        topic: &str,
        body: &str,
        body_id: u32,
        time: Nanos,
        log_time: Nanos,
        offset: u64,
    ) -> Result<(), String> {
        let window = self.options.reorder_window_ns;
        let before = std::mem::replace(&mut self.body_clocks[body_id as usize], time.0);
        let backward = time.0.saturating_add(window) < before;
        let forward = time.0 > before.saturating_add(CLOCK_GAP_NS);
        if backward || forward {
            self.report.clock_jump(ClockJump {
                topic: topic.to_owned(),
                body: body.to_owned(),
                file_offset: Some(offset),
                log_time,
                before: Nanos(before),
                after: time,
            });
        }
        if backward {
            return Err(format!(
                "{body}: time went back from {before} ns to {} ns ({} ns, window {window} ns)",
                time.0,
                before - time.0
            ));
        }
        Ok(())
    }

    /// Names the body of `pose` on `topic` (a first pose at `time` starts its clock): its name,
    /// id and the pose's frame id. `Err` (the skip's detail) past [`MAX_BODIES`] bodies.
    pub(super) fn name_body(
        &mut self,
        topic: &str,
        pose: &PoseRef<'_>,
        time: Nanos,
    ) -> std::result::Result<NamedBody, String> {
        let body = body_name(
            self.options.bodies.as_ref(),
            PoseOrigin {
                topic,
                pose_name: pose.name,
                array_index: pose.array_index,
                frame_id: pose.frame_id,
            },
        );
        let body_id = match self.bodies.get(&body) {
            Some(id) => *id,
            None if self.bodies.len() >= MAX_BODIES => {
                return Err(format!("body {body:?} after {MAX_BODIES} bodies"));
            }
            None => {
                let id = self.bodies.len() as u32; // < MAX_BODIES
                self.body_names.push(Arc::from(body.as_str()));
                self.bodies.insert(body, id);
                self.body_clocks.push(time.0);
                id
            }
        };
        Ok(NamedBody {
            body: self.body_names[body_id as usize].clone(),
            body_id,
            frame_id: Arc::from(pose.frame_id),
        })
    }

    /// Validates one decoded reference sample and buffers it.
    pub(super) fn admit_reference(
        &mut self,
        topic: &str,
        log_time: Nanos,
        sample: crate::decode::reference::DecodedReference,
        offset: u64,
    ) {
        self.report.reference_decoded += 1;
        let skip = |core: &mut Self, reason, detail| {
            core.skip(reason, topic, Some(log_time), offset, detail);
        };
        let p = sample.position_m;
        if !p.iter().all(|c| c.is_finite()) {
            let detail = format!("reference ({}, {}, {})", p.x, p.y, p.z);
            return skip(self, SkipReason::NanPose, detail);
        }
        let time = self.order_time(log_time, sample.stamp);
        // One stream id past every body's and onboard channel's.
        let stream = (2 * MAX_BODIES) as u32;
        let message = ReferenceMessage {
            topic: topic.to_owned(),
            log_time,
            stamp: sample.stamp,
            position_m: p,
        };
        let item = ReadItem::Reference(message);
        self.buffer(time, stream, item, topic, log_time, offset);
    }

    /// Validates one decoded onboard sample, converts it to Euler angles and buffers it.
    pub(super) fn admit_onboard(
        &mut self,
        topic: &str,
        channel: OnboardChannel,
        log_time: Nanos,
        sample: crate::decode::attitude::DecodedAttitude,
        offset: u64,
    ) {
        self.report.onboard_decoded += 1;
        if let Some(c) = self.report.onboard_channels.get_mut(topic) {
            c.samples_decoded += 1;
        }
        let skip = |core: &mut Self, reason, detail| {
            core.skip(reason, topic, Some(log_time), offset, detail);
        };
        let rpy_rad = match sample.value {
            AttitudeValue::RollPitchYaw(rpy) if rpy.iter().all(|c| c.is_finite()) => rpy,
            AttitudeValue::RollPitchYaw(rpy) => {
                let detail = format!("onboard roll, pitch, yaw ({}, {}, {})", rpy.x, rpy.y, rpy.z);
                return skip(self, SkipReason::NanPose, detail);
            }
            AttitudeValue::Quaternion(q) => {
                if !q.coords.iter().all(|c| c.is_finite()) {
                    let detail = format!(
                        "onboard quaternion (w {}, x {}, y {}, z {})",
                        q.w, q.i, q.j, q.k
                    );
                    return skip(self, SkipReason::NanPose, detail);
                }
                let norm = q.norm();
                if norm == 0.0 || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                    let detail = format!(
                        "onboard |q| = {norm} (w {}, x {}, y {}, z {}); accepted within {QUATERNION_NORM_TOLERANCE} of 1",
                        q.w, q.i, q.j, q.k
                    );
                    return skip(self, SkipReason::NonUnitQuaternion, detail);
                }
                let (roll, pitch, yaw) = UnitQuaternion::new_normalize(q).euler_angles();
                nalgebra::Vector3::new(roll, pitch, yaw)
            }
        };
        let time = self.order_time(log_time, sample.stamp);
        let stream = match self.onboard_streams.get(&channel) {
            Some(id) => *id,
            None if self.onboard_streams.len() >= MAX_BODIES => {
                let detail = format!("onboard channel {topic:?} after {MAX_BODIES} of them");
                return skip(self, SkipReason::TooManyBodies, detail);
            }
            None => {
                // Ids from MAX_BODIES on: never a body's (bodies are numbered below it).
                let id = (MAX_BODIES + self.onboard_streams.len()) as u32;
                self.onboard_streams.insert(channel.clone(), id);
                id
            }
        };
        let message = OnboardMessage {
            topic: topic.to_owned(),
            drone: channel.drone,
            kind: channel.kind,
            log_time,
            stamp: sample.stamp,
            rpy_rad,
        };
        let item = ReadItem::Onboard(message);
        self.buffer(time, stream, item, topic, log_time, offset);
    }

    /// The time a message is ordered by: its header stamp or its log time, as configured (a
    /// missing stamp falls back to the log time, counted).
    pub(super) fn order_time(&mut self, log_time: Nanos, stamp: Option<Nanos>) -> Nanos {
        match (self.options.time_source, stamp) {
            (TimeSource::LogTime, _) => log_time,
            (TimeSource::HeaderStamp, Some(stamp)) => stamp,
            (TimeSource::HeaderStamp, None) => {
                self.report.stamp_fallbacks += 1;
                log_time
            }
        }
    }

    /// Puts `item` of `stream` at `time` into the reorder buffer, or skips it (counted) when
    /// it comes too late or repeats a time of its stream.
    pub(super) fn buffer(
        &mut self,
        time: Nanos,
        stream: u32,
        item: ReadItem,
        topic: &str,
        log_time: Nanos,
        offset: u64,
    ) {
        let window = self.options.reorder_window_ns;
        let (reason, detail) = match self.reorder.admit(time.0, stream) {
            Admit::Accepted => {
                self.reorder.push(time.0, stream, item);
                self.report.max_buffered_poses =
                    self.report.max_buffered_poses.max(self.reorder.len());
                return;
            }
            Admit::Late { floor } => (
                SkipReason::OutOfOrder,
                format!(
                    "{} at {} ns arrived after messages up to {floor} ns were placed (window {window} ns)",
                    item.source(),
                    time.0
                ),
            ),
            Admit::Duplicate => (
                SkipReason::DuplicateTimestamp,
                format!("{} already has a message at {} ns", item.source(), time.0),
            ),
        };
        self.skip(reason, topic, Some(log_time), offset, detail);
    }
}
