//! Parsing: [`parse`] one datagram into a [`Message`].
//!
//! The layout follows `docs/natnet-protocol.md`; section numbers (§) below refer to it.
//! Every read is bounds-checked, every count is checked against the remaining bytes before
//! anything is allocated, 4.1 byte counts are verified against the bytes their items use, the
//! end-of-data tag must be 0 and nothing may follow the last field. [`parse`] never panics.
//!
//! Where the sources disagree (§11) this codec follows the C++ reference: the 8-byte precision
//! timestamp is written for ≥ 4.1 only. OptiTrack's Python client also reads it at 4.0; a 4.0
//! frame that carries it (8 bytes longer) is still read, the datagram length telling which form
//! it is.

use std::net::Ipv4Addr;

use super::message::*;
use super::wire::Reader;
use crate::error::NatNetError;

/// Bytes of one rigid-body record in frames (§7.4).
const RIGID_BODY_BYTES: usize = 38;
/// Bytes of one labeled-marker record (§7.7).
const LABELED_MARKER_BYTES: usize = 26;

/// Parses one datagram: the 4-byte header, then the payload of its message id. `version` is the
/// bitstream to decode frames and model definitions with (from NAT_SERVERINFO); other messages
/// do not depend on it. Never panics.
pub fn parse(datagram: &[u8], version: Version) -> Result<Message, NatNetError> {
    use message_id::*;
    if datagram.len() < 4 {
        return Err(NatNetError::TooShort {
            len: datagram.len(),
        });
    }
    let id = u16::from_le_bytes([datagram[0], datagram[1]]);
    let declared = usize::from(u16::from_le_bytes([datagram[2], datagram[3]]));
    let payload = &datagram[4..];
    if payload.len() != declared {
        return Err(NatNetError::LengthMismatch {
            message_id: id,
            declared,
            actual: payload.len(),
        });
    }
    let mut r = Reader::new(payload, 4);
    let message = match id {
        CONNECT => Message::Connect(parse_connect(&mut r)?),
        SERVERINFO => Message::ServerInfo(parse_server_info(&mut r)?),
        REQUEST => Message::Request(parse_text(&mut r, "request")?),
        RESPONSE => Message::Response(if payload.len() == 4 {
            Response::Status(r.i32("response")?)
        } else {
            Response::Text(parse_text(&mut r, "response")?)
        }),
        // Requests without content: some clients send a stray byte (§2), which is ignored.
        REQUEST_MODELDEF => skip_all(&mut r, Message::RequestModelDef),
        MODELDEF => Message::ModelDef(parse_model_definitions(&mut r, version)?),
        REQUEST_FRAMEOFDATA => skip_all(&mut r, Message::RequestFrameOfData),
        FRAMEOFDATA => Message::FrameOfData(parse_frame(&mut r, version)?),
        MESSAGESTRING => Message::MessageString(parse_text(&mut r, "message string")?),
        DISCONNECT => skip_all(&mut r, Message::Disconnect),
        KEEPALIVE => skip_all(&mut r, Message::KeepAlive),
        DISCONNECTBYTIMEOUT => skip_all(&mut r, Message::DisconnectByTimeout),
        ECHOREQUEST => Message::EchoRequest(r.take(payload.len(), "echo")?.to_vec()),
        ECHORESPONSE => Message::EchoResponse(r.take(payload.len(), "echo")?.to_vec()),
        DISCOVERY => Message::Discovery(r.take(payload.len(), "discovery")?.to_vec()),
        UNRECOGNIZED_REQUEST => skip_all(&mut r, Message::UnrecognizedRequest),
        _ => skip_all(&mut r, Message::Unknown { id }),
    };
    if r.remaining() != 0 {
        return Err(NatNetError::TrailingBytes {
            message_id: id,
            offset: r.offset(),
            extra: r.remaining(),
        });
    }
    Ok(message)
}

fn skip_all(r: &mut Reader<'_>, message: Message) -> Message {
    r.pos = r.buf.len();
    message
}

/// A `cstr` payload; NUL padding after the terminator is allowed.
fn parse_text(r: &mut Reader<'_>, section: &'static str) -> Result<String, NatNetError> {
    if r.remaining() == 0 {
        return Ok(String::new());
    }
    let text = r.cstr(section)?;
    if r.buf[r.pos..].iter().all(|&b| b == 0) {
        r.pos = r.buf.len();
    }
    Ok(text)
}

fn parse_connect(r: &mut Reader<'_>) -> Result<ConnectRequest, NatNetError> {
    let mut c = ConnectRequest {
        client_name: r.name256(),
        ..ConnectRequest::default()
    };
    // Only the first 269 bytes carry meaning; shorter and longer payloads are accepted (§11.5).
    if r.remaining() >= 13 {
        c.client_version = r.array("connect")?;
        c.client_natnet_version = r.array("connect")?;
        c.subscribed_data_only = r.u8("connect")? != 0;
        c.requested_bitstream = r.array("connect")?;
    }
    r.pos = r.buf.len();
    Ok(c)
}

fn parse_server_info(r: &mut Reader<'_>) -> Result<ServerInfo, NatNetError> {
    const S: &str = "server info";
    // Fixed part: name256 + two versions.
    if r.remaining() < 264 {
        return Err(NatNetError::Truncated {
            section: S,
            offset: r.offset(),
            needed: 264,
            remaining: r.remaining(),
        });
    }
    let app_name = r.name256();
    let app_version = r.array(S)?;
    let natnet_version = r.array(S)?;
    let mut info = ServerInfo {
        app_name,
        app_version,
        natnet_version,
        clock_hz: None,
        data_port: 0,
        multicast: false,
        multicast_group: Ipv4Addr::UNSPECIFIED,
    };
    if r.remaining() > 0 {
        info.clock_hz = Some(r.u64(S)?);
        info.data_port = r.u16(S)?;
        info.multicast = r.u8(S)? != 0;
        info.multicast_group = Ipv4Addr::from(r.array::<4>(S)?);
    }
    Ok(info)
}

fn parse_rigid_body_description(
    r: &mut Reader<'_>,
    version: Version,
) -> Result<RigidBodyDescription, NatNetError> {
    const S: &str = "rigid body description";
    let name = r.cstr(S)?;
    let id = r.i32(S)?;
    let parent_id = r.i32(S)?;
    let offset_m = r.vec3(S)?;
    // ≥ 3.0 (always, for the supported versions): positions, labels, then (≥ 4.0) names.
    let min_per_marker = 12 + 4 + usize::from(version >= Version::V4_0);
    let n = r.count("rigid body markers", min_per_marker)?;
    let positions = r.array_of(n, |r| r.vec3(S))?;
    let labels = r.array_of(n, |r| r.i32(S))?;
    let names = if version >= Version::V4_0 {
        r.array_of(n, |r| r.cstr("rigid body marker name"))?
    } else {
        vec![String::new(); n]
    };
    let markers = positions
        .into_iter()
        .zip(labels)
        .zip(names)
        .map(
            |((position_m, active_label), name)| RigidBodyMarkerDescription {
                position_m,
                active_label,
                name,
            },
        )
        .collect();
    Ok(RigidBodyDescription {
        name,
        id,
        parent_id,
        offset_m,
        markers,
    })
}

/// Smallest rigid-body description: empty name, id, parent, offset, marker count.
const MIN_RB_DESCRIPTION_BYTES: usize = 1 + 4 + 4 + 12 + 4;

fn parse_dataset_body(
    r: &mut Reader<'_>,
    kind: i32,
    version: Version,
) -> Result<Option<DataDescription>, NatNetError> {
    Ok(Some(match kind {
        0 => {
            let name = r.cstr("marker set description")?;
            let n = r.count("marker set description", 1)?;
            let marker_names = r.array_of(n, |r| r.cstr("marker set description"))?;
            DataDescription::MarkerSet(MarkerSetDescription { name, marker_names })
        }
        1 => DataDescription::RigidBody(parse_rigid_body_description(r, version)?),
        2 => {
            const S: &str = "skeleton description";
            let name = r.cstr(S)?;
            let id = r.i32(S)?;
            let n = r.count(S, MIN_RB_DESCRIPTION_BYTES)?;
            let bones = r.array_of(n, |r| parse_rigid_body_description(r, version))?;
            DataDescription::Skeleton(SkeletonDescription { name, id, bones })
        }
        3 => DataDescription::ForcePlate(Box::new(parse_force_plate_description(r)?)),
        4 => {
            const S: &str = "device description";
            let id = r.i32(S)?;
            let name = r.cstr(S)?;
            let serial = r.cstr(S)?;
            let device_type = r.i32(S)?;
            let channel_data_type = r.i32(S)?;
            let n = r.count(S, 1)?;
            let channel_names = r.array_of(n, |r| r.cstr(S))?;
            DataDescription::Device(DeviceDescription {
                id,
                name,
                serial,
                device_type,
                channel_data_type,
                channel_names,
            })
        }
        5 => {
            const S: &str = "camera description";
            DataDescription::Camera(CameraDescription {
                name: r.cstr(S)?,
                position_m: r.vec3(S)?,
                orientation_xyzw: r.vec4(S)?,
            })
        }
        6 => DataDescription::Asset(parse_asset_description(r, version)?),
        _ => return Ok(None),
    }))
}

/// A force plate's description (§6, type 3).
fn parse_force_plate_description(r: &mut Reader<'_>) -> Result<ForcePlateDescription, NatNetError> {
    const S: &str = "force plate description";
    let id = r.i32(S)?;
    let serial = r.cstr(S)?;
    let width_m = r.f32(S)?;
    let length_m = r.f32(S)?;
    let origin_m = r.vec3(S)?;
    let mut calibration_matrix = [[0f32; 12]; 12];
    for row in &mut calibration_matrix {
        for v in row.iter_mut() {
            *v = r.f32(S)?;
        }
    }
    let mut corners_m = [[0f32; 3]; 4];
    for c in &mut corners_m {
        *c = r.vec3(S)?;
    }
    let plate_type = r.i32(S)?;
    let channel_data_type = r.i32(S)?;
    let n = r.count(S, 1)?;
    let channel_names = r.array_of(n, |r| r.cstr(S))?;
    Ok(ForcePlateDescription {
        id,
        serial,
        width_m,
        length_m,
        origin_m,
        calibration_matrix,
        corners_m,
        plate_type,
        channel_data_type,
        channel_names,
    })
}

/// An asset's description (§6, type 6): its rigid bodies and markers.
fn parse_asset_description(
    r: &mut Reader<'_>,
    version: Version,
) -> Result<AssetDescription, NatNetError> {
    const S: &str = "asset description";
    let name = r.cstr(S)?;
    let asset_type = r.i32(S)?;
    let id = r.i32(S)?;
    let n = r.count(S, MIN_RB_DESCRIPTION_BYTES)?;
    let rigid_bodies = r.array_of(n, |r| parse_rigid_body_description(r, version))?;
    let n = r.count(S, 1 + 4 + 12 + 4 + 2)?;
    let markers = r.array_of(n, |r| {
        Ok(AssetMarkerDescription {
            name: r.cstr(S)?,
            id: r.i32(S)?,
            position_m: r.vec3(S)?,
            size_m: r.f32(S)?,
            params: r.i16(S)?,
        })
    })?;
    Ok(AssetDescription {
        name,
        asset_type,
        id,
        rigid_bodies,
        markers,
    })
}

fn parse_model_definitions(
    r: &mut Reader<'_>,
    version: Version,
) -> Result<ModelDefinitions, NatNetError> {
    version.check_supported()?;
    let counted = version.has_byte_counts();
    let n = r.count("model definitions", if counted { 8 } else { 4 })?;
    let mut datasets = Vec::with_capacity(n);
    for _ in 0..n {
        let type_offset = r.offset();
        let kind = r.i32("dataset type")?;
        if counted {
            let count_offset = r.offset();
            let mut body = r.byte_counted("dataset")?;
            match parse_dataset_body(&mut body, kind, version)? {
                Some(d) => {
                    body.finish_counted("dataset", count_offset)?;
                    datasets.push(d);
                }
                None => datasets.push(DataDescription::Unknown {
                    kind,
                    body: body.buf.to_vec(),
                }),
            }
        } else {
            match parse_dataset_body(r, kind, version)? {
                Some(d) => datasets.push(d),
                None => {
                    return Err(NatNetError::UnknownDatasetType {
                        kind,
                        offset: type_offset,
                    });
                }
            }
        }
    }
    Ok(ModelDefinitions { datasets })
}

fn parse_rigid_body(r: &mut Reader<'_>, section: &'static str) -> Result<RigidBody, NatNetError> {
    Ok(RigidBody {
        id: r.i32(section)?,
        position: r.vec3(section)?,
        orientation_xyzw: r.vec4(section)?,
        mean_error_m: r.f32(section)?,
        tracking_valid: r.i16(section)? & 0x01 != 0,
    })
}

fn parse_labeled_marker(
    r: &mut Reader<'_>,
    section: &'static str,
) -> Result<LabeledMarker, NatNetError> {
    Ok(LabeledMarker {
        id: r.i32(section)?,
        position_m: r.vec3(section)?,
        size_m: r.f32(section)?,
        params: r.i16(section)?,
        residual_m: r.f32(section)?,
    })
}

fn parse_analog(r: &mut Reader<'_>, section: &'static str) -> Result<AnalogData, NatNetError> {
    let id = r.i32(section)?;
    let n = r.count(section, 4)?;
    let channels = r.array_of(n, |r| {
        let n = r.count(section, 4)?;
        r.array_of(n, |r| r.f32(section))
    })?;
    Ok(AnalogData { id, channels })
}

/// A frame section: `i32 count`, (≥ 4.1) `i32 byte_count`, then the items.
fn section<T>(
    r: &mut Reader<'_>,
    version: Version,
    name: &'static str,
    min_item_bytes: usize,
    item: impl FnMut(&mut Reader<'_>) -> Result<T, NatNetError>,
) -> Result<Vec<T>, NatNetError> {
    if version.has_byte_counts() {
        let count_offset = r.offset();
        let count = r.i32(name)?;
        let bytes_offset = r.offset();
        let mut body = r.byte_counted(name)?;
        let remaining = body.remaining();
        let n = usize::try_from(count)
            .ok()
            .filter(|&n| n.saturating_mul(min_item_bytes) <= remaining)
            .ok_or(NatNetError::BadCount {
                section: name,
                offset: count_offset,
                count,
                min_item_bytes,
                remaining,
            })?;
        let items = body.array_of(n, item)?;
        body.finish_counted(name, bytes_offset)?;
        Ok(items)
    } else {
        let n = r.count(name, min_item_bytes)?;
        r.array_of(n, item)
    }
}

fn parse_frame(r: &mut Reader<'_>, version: Version) -> Result<FrameOfData, NatNetError> {
    version.check_supported()?;
    let v = version;
    let mut f = FrameOfData {
        frame_number: r.i32("frame number")?,
        ..FrameOfData::default()
    };
    f.marker_sets = section(r, v, "marker sets", 5, |r| {
        let name = r.cstr("marker sets")?;
        let n = r.count("marker set markers", 12)?;
        let positions_m = r.array_of(n, |r| r.vec3("marker sets"))?;
        Ok(MarkerSet { name, positions_m })
    })?;
    f.legacy_markers = section(r, v, "legacy markers", 12, |r| r.vec3("legacy markers"))?;
    f.rigid_bodies = section(r, v, "rigid bodies", RIGID_BODY_BYTES, |r| {
        parse_rigid_body(r, "rigid bodies")
    })?;
    f.skeletons = section(r, v, "skeletons", 8, |r| {
        let id = r.i32("skeletons")?;
        let n = r.count("skeleton bones", RIGID_BODY_BYTES)?;
        let bones = r.array_of(n, |r| parse_rigid_body(r, "skeleton bones"))?;
        Ok(Skeleton { id, bones })
    })?;
    if v.has_byte_counts() {
        f.assets = section(r, v, "assets", 12, |r| {
            let id = r.i32("assets")?;
            let n = r.count("asset rigid bodies", RIGID_BODY_BYTES)?;
            let rigid_bodies = r.array_of(n, |r| parse_rigid_body(r, "asset rigid bodies"))?;
            let n = r.count("asset markers", LABELED_MARKER_BYTES)?;
            let markers = r.array_of(n, |r| parse_labeled_marker(r, "asset markers"))?;
            Ok(Asset {
                id,
                rigid_bodies,
                markers,
            })
        })?;
    }
    f.labeled_markers = section(r, v, "labeled markers", LABELED_MARKER_BYTES, |r| {
        parse_labeled_marker(r, "labeled markers")
    })?;
    f.force_plates = section(r, v, "force plates", 8, |r| parse_analog(r, "force plates"))?;
    f.devices = section(r, v, "devices", 8, |r| parse_analog(r, "devices"))?;
    const S: &str = "frame suffix";
    f.timecode = r.u32(S)?;
    f.timecode_subframe = r.u32(S)?;
    f.timestamp_s = r.f64(S)?;
    f.camera_mid_exposure_ticks = r.u64(S)?;
    f.camera_data_received_ticks = r.u64(S)?;
    f.transmit_ticks = r.u64(S)?;
    // 4.1 has the precision stamp. At 4.0 the C++ reference has none, OptiTrack's Python
    // client expects one (§11.1): the suffix ends the datagram, so the length decides — the
    // stamp is read at 4.0 only when exactly 8 + 2 + 4 bytes remain.
    let stamp_at_4_0 = v == Version::V4_0 && r.remaining() == 8 + 2 + 4;
    if v.has_byte_counts() || stamp_at_4_0 {
        f.precision_timestamp_s = r.u32(S)?;
        f.precision_timestamp_fraction = r.u32(S)?;
    }
    f.params = FrameParams(r.i16(S)?);
    let tag_offset = r.offset();
    let tag = r.i32("end-of-data tag")?;
    if tag != 0 {
        return Err(NatNetError::BadEndTag {
            offset: tag_offset,
            found: tag,
        });
    }
    Ok(f)
}
