//! Encoding: [`encode`] / [`try_encode`] a [`Message`] into one datagram (the Motive emulator's
//! and the tests' side of the codec; the layout of `docs/natnet-protocol.md`).

use super::message::*;
use super::wire::Writer;
use crate::error::NatNetError;

/// Encodes one message as a datagram (header included) for bitstream `version`.
///
/// # Panics
///
/// If the payload exceeds 65 535 bytes (see [`try_encode`]), or if `version` is unsupported
/// for a frame or model definitions.
#[allow(clippy::expect_used)] // documented panic; try_encode is the fallible form
pub fn encode(message: &Message, version: Version) -> Vec<u8> {
    try_encode(message, version).expect("NatNet message cannot be encoded")
}

/// Encodes one message as a datagram (header included) for bitstream `version`; an error if the
/// payload would exceed 65 535 bytes, or if `version` is unsupported for a frame or model
/// definitions. Fields that `version` does not have (assets and the precision timestamp below
/// 4.1, marker names below 4.0) are left out.
pub fn try_encode(message: &Message, version: Version) -> Result<Vec<u8>, NatNetError> {
    let mut w = Writer::default();
    w.u16(message.id());
    w.u16(0);
    match message {
        Message::Connect(c) => {
            w.name256(&c.client_name);
            w.buf.extend_from_slice(&c.client_version);
            w.buf.extend_from_slice(&c.client_natnet_version);
            w.u8(u8::from(c.subscribed_data_only));
            w.buf.extend_from_slice(&c.requested_bitstream);
            // As the C++ sample: 269 bytes of structure and 4 zero bytes.
            w.i32(0);
        }
        Message::ServerInfo(s) => {
            w.name256(&s.app_name);
            w.buf.extend_from_slice(&s.app_version);
            w.buf.extend_from_slice(&s.natnet_version);
            if let Some(hz) = s.clock_hz {
                w.u64(hz);
                w.u16(s.data_port);
                w.u8(u8::from(s.multicast));
                w.buf.extend_from_slice(&s.multicast_group.octets());
            }
        }
        Message::Request(text) | Message::MessageString(text) => w.cstr(text),
        Message::Response(Response::Status(s)) => w.i32(*s),
        Message::Response(Response::Value(v)) => w.f32(*v),
        Message::Response(Response::Text(t)) => {
            w.cstr(t);
            // A 4-byte payload would read back as a number: pad with one more NUL.
            if w.buf.len() - 4 == 4 {
                w.u8(0);
            }
        }
        Message::ModelDef(m) => {
            version.check_supported()?;
            write_model_definitions(&mut w, m, version);
        }
        Message::FrameOfData(f) => {
            version.check_supported()?;
            write_frame(&mut w, f, version);
        }
        Message::EchoRequest(p) | Message::EchoResponse(p) | Message::Discovery(p) => {
            w.buf.extend_from_slice(p);
        }
        Message::RequestModelDef
        | Message::RequestFrameOfData
        | Message::Disconnect
        | Message::KeepAlive
        | Message::DisconnectByTimeout
        | Message::UnrecognizedRequest
        | Message::Unknown { .. } => {}
    }
    let len = w.buf.len() - 4;
    let Ok(len16) = u16::try_from(len) else {
        return Err(NatNetError::PayloadTooLarge {
            message_id: message.id(),
            len,
        });
    };
    w.buf[2..4].copy_from_slice(&len16.to_le_bytes());
    Ok(w.buf)
}

fn write_rigid_body_description(w: &mut Writer, rb: &RigidBodyDescription, version: Version) {
    w.cstr(&rb.name);
    w.i32(rb.id);
    w.i32(rb.parent_id);
    w.floats(&rb.offset_m);
    w.len_i32(rb.markers.len());
    for m in &rb.markers {
        w.floats(&m.position_m);
    }
    for m in &rb.markers {
        w.i32(m.active_label);
    }
    if version >= Version::V4_0 {
        for m in &rb.markers {
            w.cstr(&m.name);
        }
    }
}

fn write_names(w: &mut Writer, names: &[String]) {
    w.len_i32(names.len());
    for n in names {
        w.cstr(n);
    }
}

fn write_dataset_body(w: &mut Writer, d: &DataDescription, version: Version) {
    match d {
        DataDescription::MarkerSet(m) => {
            w.cstr(&m.name);
            write_names(w, &m.marker_names);
        }
        DataDescription::RigidBody(rb) => write_rigid_body_description(w, rb, version),
        DataDescription::Skeleton(s) => {
            w.cstr(&s.name);
            w.i32(s.id);
            w.len_i32(s.bones.len());
            for b in &s.bones {
                write_rigid_body_description(w, b, version);
            }
        }
        DataDescription::ForcePlate(p) => {
            w.i32(p.id);
            w.cstr(&p.serial);
            w.f32(p.width_m);
            w.f32(p.length_m);
            w.floats(&p.origin_m);
            for row in &p.calibration_matrix {
                w.floats(row);
            }
            for c in &p.corners_m {
                w.floats(c);
            }
            w.i32(p.plate_type);
            w.i32(p.channel_data_type);
            write_names(w, &p.channel_names);
        }
        DataDescription::Device(d) => {
            w.i32(d.id);
            w.cstr(&d.name);
            w.cstr(&d.serial);
            w.i32(d.device_type);
            w.i32(d.channel_data_type);
            write_names(w, &d.channel_names);
        }
        DataDescription::Camera(c) => {
            w.cstr(&c.name);
            w.floats(&c.position_m);
            w.floats(&c.orientation_xyzw);
        }
        DataDescription::Asset(a) => {
            w.cstr(&a.name);
            w.i32(a.asset_type);
            w.i32(a.id);
            w.len_i32(a.rigid_bodies.len());
            for rb in &a.rigid_bodies {
                write_rigid_body_description(w, rb, version);
            }
            w.len_i32(a.markers.len());
            for m in &a.markers {
                w.cstr(&m.name);
                w.i32(m.id);
                w.floats(&m.position_m);
                w.f32(m.size_m);
                w.i16(m.params);
            }
        }
        DataDescription::Unknown { body, .. } => w.buf.extend_from_slice(body),
    }
}

fn dataset_kind(d: &DataDescription) -> i32 {
    match d {
        DataDescription::MarkerSet(_) => 0,
        DataDescription::RigidBody(_) => 1,
        DataDescription::Skeleton(_) => 2,
        DataDescription::ForcePlate(_) => 3,
        DataDescription::Device(_) => 4,
        DataDescription::Camera(_) => 5,
        DataDescription::Asset(_) => 6,
        DataDescription::Unknown { kind, .. } => *kind,
    }
}

fn write_model_definitions(w: &mut Writer, m: &ModelDefinitions, version: Version) {
    // Unknown datasets can only be framed with a byte count (≥ 4.1); below they are left out.
    let datasets: Vec<&DataDescription> = m
        .datasets
        .iter()
        .filter(|d| version.has_byte_counts() || !matches!(d, DataDescription::Unknown { .. }))
        .collect();
    w.len_i32(datasets.len());
    for d in datasets {
        w.i32(dataset_kind(d));
        if version.has_byte_counts() {
            let at = w.placeholder();
            write_dataset_body(w, d, version);
            w.patch_byte_count(at);
        } else {
            write_dataset_body(w, d, version);
        }
    }
}

fn write_rigid_body(w: &mut Writer, rb: &RigidBody) {
    w.i32(rb.id);
    w.floats(&rb.position);
    w.floats(&rb.orientation_xyzw);
    w.f32(rb.mean_error_m);
    w.i16(i16::from(rb.tracking_valid));
}

fn write_labeled_marker(w: &mut Writer, m: &LabeledMarker) {
    w.i32(m.id);
    w.floats(&m.position_m);
    w.f32(m.size_m);
    w.i16(m.params);
    w.f32(m.residual_m);
}

fn write_analog(w: &mut Writer, a: &AnalogData) {
    w.i32(a.id);
    w.len_i32(a.channels.len());
    for c in &a.channels {
        w.len_i32(c.len());
        w.floats(c);
    }
}

fn write_section<T>(w: &mut Writer, version: Version, items: &[T], item: impl Fn(&mut Writer, &T)) {
    w.len_i32(items.len());
    let at = version.has_byte_counts().then(|| w.placeholder());
    for i in items {
        item(w, i);
    }
    if let Some(at) = at {
        w.patch_byte_count(at);
    }
}

fn write_frame(w: &mut Writer, f: &FrameOfData, v: Version) {
    w.i32(f.frame_number);
    write_section(w, v, &f.marker_sets, |w, m| {
        w.cstr(&m.name);
        w.len_i32(m.positions_m.len());
        for p in &m.positions_m {
            w.floats(p);
        }
    });
    write_section(w, v, &f.legacy_markers, |w, p| w.floats(p));
    write_section(w, v, &f.rigid_bodies, write_rigid_body);
    write_section(w, v, &f.skeletons, |w, s| {
        w.i32(s.id);
        w.len_i32(s.bones.len());
        for b in &s.bones {
            write_rigid_body(w, b);
        }
    });
    if v.has_byte_counts() {
        write_section(w, v, &f.assets, |w, a| {
            w.i32(a.id);
            w.len_i32(a.rigid_bodies.len());
            for rb in &a.rigid_bodies {
                write_rigid_body(w, rb);
            }
            w.len_i32(a.markers.len());
            for m in &a.markers {
                write_labeled_marker(w, m);
            }
        });
    }
    write_section(w, v, &f.labeled_markers, write_labeled_marker);
    write_section(w, v, &f.force_plates, write_analog);
    write_section(w, v, &f.devices, write_analog);
    w.u32(f.timecode);
    w.u32(f.timecode_subframe);
    w.f64(f.timestamp_s);
    w.u64(f.camera_mid_exposure_ticks);
    w.u64(f.camera_data_received_ticks);
    w.u64(f.transmit_ticks);
    if v.has_byte_counts() {
        w.u32(f.precision_timestamp_s);
        w.u32(f.precision_timestamp_fraction);
    }
    w.i16(f.params.0);
    w.i32(0);
}
