//! Which channels the reader decodes: each channel's schema identified as poses, onboard
//! attitude samples or the recorded reference (or ignored, with why), and the body a channel's
//! last pose was given.

use std::sync::Arc;

use super::{Core, TF_STATIC_TOPIC};
use crate::decode::attitude::AttitudeSchema;
use crate::decode::reference::ReferenceSchema;
use crate::decode::{PoseRef, PoseSchema, SchemaMatch};
use crate::onboard::{OnboardChannel, OnboardKind, conventional_channel};
use crate::report::{IgnoredChannel, OnboardChannelReport, SkipReason};

pub(super) struct SchemaInfo {
    pub(super) name: String,
    pub(super) encoding: String,
    /// Kept only where decoding needs it (`NamedPoseArray`'s layout).
    pub(super) data: Vec<u8>,
}

pub(super) struct ChannelState {
    pub(super) topic: Arc<str>,
    pub(super) schema_name: String,
    /// The body of the channel's last admitted pose.
    pub(super) last_body: Option<LastBody>,
    pub(super) decoder: Option<PoseSchema>,
    pub(super) onboard: Option<(AttitudeSchema, OnboardChannel)>,
    pub(super) reference: Option<ReferenceSchema>,
}

/// The body a channel's last pose was given, by what named it: most channels carry one body in
/// one frame, so the naming rule and the body table are consulted only when that changes.
pub(super) struct LastBody {
    pub(super) name: Option<String>,
    pub(super) array_index: Option<usize>,
    pub(super) named: NamedBody,
}

impl LastBody {
    /// Whether `pose` is named as the last pose was (the body name is a function of these and
    /// the channel's topic).
    pub(super) fn names(&self, pose: &PoseRef<'_>) -> bool {
        self.name.as_deref() == pose.name
            && self.array_index == pose.array_index
            && *self.named.frame_id == *pose.frame_id
    }
}

/// A pose's body as [`Core::name_body`] named it, with the strings its poses share.
#[derive(Clone)]
pub(super) struct NamedBody {
    pub(super) body: Arc<str>,
    pub(super) body_id: u32,
    pub(super) frame_id: Arc<str>,
}

/// What [`Core::identify`] found a channel to carry.
pub(super) enum Found {
    /// Onboard attitude samples of a drone.
    Onboard(AttitudeSchema, OnboardChannel),
    /// The recorded formation reference.
    Reference(ReferenceSchema),
    /// Poses, or nothing the reader decodes.
    Other(SchemaMatch),
}

impl Core {
    pub(super) fn add_channel(&mut self, channel: mcap::records::Channel, offset: u64) {
        if self.channels.contains_key(&channel.id) {
            return; // the summary section repeats channels; the first declaration stands
        }
        let (schema_name, schema_encoding, found) = self.identify(&channel);
        let (found, onboard, reference) = match found {
            Found::Onboard(schema, onboard) => {
                self.report.onboard_channels.insert(
                    channel.topic.clone(),
                    OnboardChannelReport {
                        drone: onboard.drone.clone(),
                        kind: onboard.kind,
                        schema_name: schema.schema_name().to_owned(),
                        ..OnboardChannelReport::default()
                    },
                );
                (SchemaMatch::NotPose, Some((schema, onboard)), None)
            }
            Found::Reference(schema) => (SchemaMatch::NotPose, None, Some(schema)),
            Found::Other(found) => (found, None, None),
        };
        let decoder = match found {
            _ if onboard.is_some() || reference.is_some() => None,
            SchemaMatch::Pose(schema) => Some(schema),
            SchemaMatch::NotPose | SchemaMatch::Unknown(_) => {
                let reason = match &found {
                    SchemaMatch::Unknown(reason) => reason.clone(),
                    _ => String::new(),
                };
                if !reason.is_empty() {
                    *self
                        .report
                        .unknown_schemas
                        .entry(schema_name.clone())
                        .or_insert(0) += 1;
                    self.skip(
                        SkipReason::UnknownSchema,
                        &channel.topic,
                        None,
                        offset,
                        format!("channel {} on {}: {reason}", channel.id, channel.topic),
                    );
                }
                self.report
                    .ignored_channels
                    .entry(channel.topic.clone())
                    .or_insert_with(|| IgnoredChannel {
                        schema_name: schema_name.clone(),
                        schema_encoding,
                        message_encoding: channel.message_encoding.clone(),
                        reason,
                        messages: 0,
                    });
                None
            }
        };
        self.channels.insert(
            channel.id,
            ChannelState {
                topic: Arc::from(channel.topic),
                schema_name,
                last_body: None,
                decoder,
                onboard,
                reference,
            },
        );
    }

    /// What a channel carries: its schema's name and encoding, and poses, onboard samples or
    /// neither (with why).
    pub(super) fn identify(&self, channel: &mcap::records::Channel) -> (String, String, Found) {
        let (schema_name, schema_encoding, schema_data) = match channel.schema_id {
            0 => {
                let why = SchemaMatch::Unknown("no schema".to_owned());
                return (String::new(), String::new(), Found::Other(why));
            }
            id => match self.schemas.get(&id) {
                Some(s) => (s.name.clone(), s.encoding.clone(), s.data.as_slice()),
                None => {
                    let why = SchemaMatch::Unknown(format!("schema id {id} was never declared"));
                    return (String::new(), String::new(), Found::Other(why));
                }
            },
        };
        if self.options.reference_topic.as_deref() == Some(channel.topic.as_str()) {
            let found = match ReferenceSchema::identify(
                &schema_name,
                &schema_encoding,
                &channel.message_encoding,
            ) {
                Ok(schema) => Found::Reference(schema),
                Err(why) => Found::Other(SchemaMatch::Unknown(format!(
                    "the reference channel: {why}"
                ))),
            };
            return (schema_name, schema_encoding, found);
        }
        if let Some(found) = self.identify_onboard(channel, &schema_name, &schema_encoding) {
            return (schema_name, schema_encoding, found);
        }
        if channel.topic == TF_STATIC_TOPIC {
            return (
                schema_name,
                schema_encoding,
                Found::Other(SchemaMatch::NotPose),
            );
        }
        let found = PoseSchema::identify(
            &schema_name,
            &schema_encoding,
            &channel.message_encoding,
            schema_data,
        );
        (schema_name, schema_encoding, Found::Other(found))
    }

    /// What an onboard channel (mapped by the options, or by the topic convention) carries:
    /// its attitude schema, or why not; `None` when the channel is no onboard channel (or a
    /// conventional topic of a schema that is not an attitude).
    fn identify_onboard(
        &self,
        channel: &mcap::records::Channel,
        schema_name: &str,
        schema_encoding: &str,
    ) -> Option<Found> {
        let mapped = self.options.onboard.get(&channel.topic);
        let onboard = mapped
            .cloned()
            .or_else(|| conventional_channel(&channel.topic))?;
        let unknown = |why: String| Some(Found::Other(SchemaMatch::Unknown(why)));
        match AttitudeSchema::identify(schema_name, schema_encoding, &channel.message_encoding) {
            Some(Ok(AttitudeSchema::Imu)) if onboard.kind == OnboardKind::Setpoint => {
                unknown(format!(
                    "{schema_name} on the onboard set-point channel of {}: an IMU message \
                 carries an estimate (QuaternionStamped or Vector3Stamped for a set-point)",
                    onboard.drone
                ))
            }
            Some(Ok(schema)) => Some(Found::Onboard(schema, onboard)),
            Some(Err(why)) => unknown(why),
            None if mapped.is_some() => unknown(format!(
                "{schema_name:?} on the onboard {} channel of {} is not an attitude \
                 schema (QuaternionStamped, Vector3Stamped, Imu)",
                onboard.kind, onboard.drone
            )),
            None => None,
        }
    }
}

/// The schema name of a decoded channel's messages.
pub(super) fn channel_schema(
    decoder: Option<PoseSchema>,
    onboard: Option<&(AttitudeSchema, OnboardChannel)>,
    reference: Option<ReferenceSchema>,
) -> &'static str {
    match (decoder, onboard, reference) {
        (Some(schema), _, _) => schema.schema_name(),
        (_, Some((schema, _)), _) => schema.schema_name(),
        (_, _, Some(schema)) => schema.schema_name(),
        _ => "",
    }
}
