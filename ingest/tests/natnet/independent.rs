//! Cross-check with OptiTrack's own depacketizer: the Python SDK's `NatNetClient` unpacking
//! methods (natnetsdk 4.1.1, `scripts/pytools/natnet_decode.py`) decode the datagrams our
//! encoder writes, for 3.0, 3.1, 4.0 and 4.1, with something in every section, and must find
//! the same values. Needs the venv of `scripts/setup-test-tools.sh`; fails without it.
//!
//! Where natnetsdk departs from the protocol notes, the test says so and checks around it:
//! - it reads the 8-byte precision timestamp for every 4.x stream (§11.1), so it cannot decode
//!   a 4.0 frame as the C++ reference writes it (ours): it runs out of bytes. A 4.0 frame is a
//!   3.x frame on the wire, so the values are checked by decoding the same bytes as 3.1;
//! - it reports labeled-marker residuals in millimetres (it multiplies by 1000), asset-marker
//!   residuals in metres;
//! - it never reads the frame's end-of-data tag: it consumes the payload less 4 bytes.

use std::ffi::OsStr;

use quadtwin_ingest::natnet::*;
use quadtwin_test_support::pytool_json;
use serde_json::Value;

use crate::common::*;

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Decodes `(version, datagram)` pairs with natnetsdk.
fn natnetsdk(datagrams: &[(Version, Vec<u8>)]) -> Vec<Value> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("datagrams.txt");
    let lines: String = datagrams
        .iter()
        .map(|(v, b)| format!("{v} {}\n", hex(b)))
        .collect();
    std::fs::write(&path, lines).unwrap();
    let out = pytool_json("natnet_decode.py", &[OsStr::new(&path)]);
    out.as_array().unwrap().clone()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn i(v: &Value) -> i64 {
    v.as_i64().unwrap_or_else(|| panic!("not an integer: {v}"))
}

fn list(v: &Value) -> &Vec<Value> {
    v.as_array().unwrap_or_else(|| panic!("not a list: {v}"))
}

/// natnetsdk widens each f32 to a Python float exactly; serde_json's text-to-f64 may be off
/// in the last bit, which rounding back to f32 removes: the comparison is exact in f32.
fn f32_of(v: &Value) -> f32 {
    f(v) as f32
}

fn assert_floats(py: &Value, ours: &[f32], what: &str) {
    let py: Vec<f32> = list(py).iter().map(f32_of).collect();
    assert_eq!(py, ours, "{what}");
}

fn assert_rigid_body(py: &Value, rb: &RigidBody, error_key: &str) {
    assert_eq!(i(&py["id_num"]), i64::from(rb.id));
    assert_floats(&py["pos"], &rb.position, "position");
    assert_floats(&py["rot"], &rb.orientation_xyzw, "orientation");
    assert_eq!(f32_of(&py[error_key]), rb.mean_error_m);
}

fn assert_frame(py: &Value, ours: &FrameOfData, version: Version) {
    assert!(
        py["error"].is_null(),
        "natnetsdk at {version}: {}",
        py["error"]
    );
    // natnetsdk stops before the end-of-data tag.
    assert_eq!(i(&py["consumed"]), i(&py["payload_len"]) - 4);
    let d = &py["decoded"];
    assert_eq!(
        i(&d["prefix_data"]["frame_number"]),
        i64::from(ours.frame_number)
    );

    let sets = list(&d["marker_set_data"]["marker_data_list"]);
    assert_eq!(sets.len(), ours.marker_sets.len());
    for (p, o) in sets.iter().zip(&ours.marker_sets) {
        assert_eq!(p["model_name"], o.name.as_str());
        let flat: Vec<f32> = o.positions_m.iter().flatten().copied().collect();
        let py_flat: Vec<Value> = list(&p["marker_pos_list"])
            .iter()
            .flat_map(|x| list(x).clone())
            .collect();
        assert_floats(&Value::Array(py_flat), &flat, "marker set positions");
    }
    let legacy = list(&d["legacy_other_markers"]["marker_pos_list"]);
    assert_eq!(legacy.len(), ours.legacy_markers.len());
    for (p, o) in legacy.iter().zip(&ours.legacy_markers) {
        assert_floats(p, o, "legacy marker");
    }

    let bodies = list(&d["rigid_body_data"]["rigid_body_list"]);
    assert_eq!(bodies.len(), ours.rigid_bodies.len());
    for (p, o) in bodies.iter().zip(&ours.rigid_bodies) {
        assert_rigid_body(p, o, "error");
        assert_eq!(p["tracking_valid"], o.tracking_valid);
    }

    let skeletons = list(&d["skeleton_data"]["skeleton_list"]);
    assert_eq!(skeletons.len(), ours.skeletons.len());
    for (p, o) in skeletons.iter().zip(&ours.skeletons) {
        assert_eq!(i(&p["id_num"]), i64::from(o.id));
        let bones = list(&p["rigid_body_list"]);
        assert_eq!(bones.len(), o.bones.len());
        for (pb, ob) in bones.iter().zip(&o.bones) {
            assert_rigid_body(pb, ob, "error");
            assert_eq!(pb["tracking_valid"], ob.tracking_valid);
        }
    }

    if version >= Version::V4_1 {
        let assets = list(&d["asset_data"]["asset_list"]);
        assert_eq!(assets.len(), ours.assets.len());
        for (p, o) in assets.iter().zip(&ours.assets) {
            assert_eq!(i(&p["asset_id"]), i64::from(o.id));
            for (pb, ob) in list(&p["rigid_body_list"]).iter().zip(&o.rigid_bodies) {
                assert_rigid_body(pb, ob, "mean_error");
                assert_eq!(i(&pb["param"]), i64::from(ob.tracking_valid));
            }
            let markers = list(&p["marker_list"]);
            assert_eq!(markers.len(), o.markers.len());
            for (pm, om) in markers.iter().zip(&o.markers) {
                assert_eq!(i(&pm["marker_id"]), i64::from(om.id));
                assert_floats(&pm["pos"], &om.position_m, "asset marker");
                assert_eq!(f32_of(&pm["marker_size"]), om.size_m);
                assert_eq!(i(&pm["marker_params"]), i64::from(om.params));
                // Asset-marker residuals: metres, as sent.
                assert_eq!(f32_of(&pm["residual"]), om.residual_m);
            }
        }
    }

    let labeled = list(&d["labeled_marker_data"]["labeled_marker_list"]);
    assert_eq!(labeled.len(), ours.labeled_markers.len());
    for (p, o) in labeled.iter().zip(&ours.labeled_markers) {
        assert_eq!(i(&p["id_num"]), i64::from(o.id));
        assert_floats(&p["pos"], &o.position_m, "labeled marker");
        assert_eq!(f32_of(&p["size"]), o.size_m);
        assert_eq!(i(&p["param"]), i64::from(o.params));
        // natnetsdk converts labeled-marker residuals to millimetres.
        assert!((f(&p["residual"]) - f64::from(o.residual_m) * 1000.0).abs() < 1e-9);
    }

    for (key, list_key, ours) in [
        ("force_plate_data", "force_plate_list", &ours.force_plates),
        ("device_data", "device_list", &ours.devices),
    ] {
        let items = list(&d[key][list_key]);
        assert_eq!(items.len(), ours.len(), "{key}");
        for (p, o) in items.iter().zip(ours) {
            assert_eq!(i(&p["id_num"]), i64::from(o.id));
            let channels = list(&p["channel_data_list"]);
            assert_eq!(channels.len(), o.channels.len());
            for (pc, oc) in channels.iter().zip(&o.channels) {
                let samples: Vec<Value> = list(&pc["frame_list"])
                    .iter()
                    .flat_map(|x| list(x).clone())
                    .collect();
                assert_floats(&Value::Array(samples), oc, key);
            }
        }
    }

    let s = &d["suffix_data"];
    assert_eq!(i(&s["timecode"]), i64::from(ours.timecode));
    assert_eq!(i(&s["timecode_sub"]), i64::from(ours.timecode_subframe));
    assert!((f(&s["timestamp"]) - ours.timestamp_s).abs() < 1e-12);
    assert_eq!(
        s["stamp_camera_mid_exposure"].as_u64(),
        Some(ours.camera_mid_exposure_ticks)
    );
    assert_eq!(
        s["stamp_data_received"].as_u64(),
        Some(ours.camera_data_received_ticks)
    );
    assert_eq!(s["stamp_transmit"].as_u64(), Some(ours.transmit_ticks));
    if version >= Version::V4_1 {
        assert_eq!(
            i(&s["prec_timestamp_secs"]),
            i64::from(ours.precision_timestamp_s)
        );
        assert_eq!(
            i(&s["prec_timestamp_frac_secs"]),
            i64::from(ours.precision_timestamp_fraction)
        );
    }
    assert_eq!(i(&s["param"]), i64::from(ours.params.0));
    assert_eq!(s["is_recording"], ours.params.recording());
    assert_eq!(s["tracked_models_changed"], ours.params.models_changed());
}

fn assert_rb_description(p: &Value, o: &RigidBodyDescription, version: Version) {
    assert_eq!(p["sz_name"], o.name.as_str());
    assert_eq!(i(&p["id_num"]), i64::from(o.id));
    assert_eq!(i(&p["parent_id"]), i64::from(o.parent_id));
    assert_floats(&p["pos"], &o.offset_m, "offset");
    let markers = list(&p["rb_marker_list"]);
    assert_eq!(markers.len(), o.markers.len());
    for (pm, om) in markers.iter().zip(&o.markers) {
        assert_floats(&pm["pos"], &om.position_m, "body marker");
        assert_eq!(i(&pm["active_label"]), i64::from(om.active_label));
        if version >= Version::V4_0 {
            assert_eq!(pm["marker_name"], om.name.as_str());
        }
    }
}

fn assert_model_definitions(py: &Value, ours: &ModelDefinitions, version: Version) {
    assert!(
        py["error"].is_null(),
        "natnetsdk at {version}: {}",
        py["error"]
    );
    assert_eq!(py["consumed"], py["payload_len"]);
    let d = &py["decoded"];
    let mut n = 0;
    for dataset in &ours.datasets {
        n += 1;
        match dataset {
            DataDescription::MarkerSet(o) => {
                let p = &d["marker_set_list"][0];
                assert_eq!(p["marker_set_name"], o.name.as_str());
                let names: Vec<&str> = list(&p["marker_names_list"])
                    .iter()
                    .map(|x| x.as_str().unwrap())
                    .collect();
                assert_eq!(names, o.marker_names);
            }
            DataDescription::RigidBody(_) => {}
            DataDescription::Skeleton(o) => {
                let p = &d["skeleton_list"][0];
                assert_eq!(p["name"], o.name.as_str());
                assert_eq!(i(&p["id_num"]), i64::from(o.id));
                for (pb, ob) in list(&p["rigid_body_description_list"]).iter().zip(&o.bones) {
                    assert_rb_description(pb, ob, version);
                }
            }
            DataDescription::ForcePlate(o) => {
                let p = &d["force_plate_list"][0];
                assert_eq!(i(&p["id_num"]), i64::from(o.id));
                assert_eq!(p["serial_number"], o.serial.as_str());
                assert_eq!(f32_of(&p["width"]), o.width_m);
                assert_eq!(f32_of(&p["length"]), o.length_m);
                assert_floats(&p["position"], &o.origin_m, "plate origin");
                for (pr, or) in list(&p["cal_matrix"]).iter().zip(&o.calibration_matrix) {
                    assert_floats(pr, or, "calibration row");
                }
                for (pc, oc) in list(&p["corners"]).iter().zip(&o.corners_m) {
                    assert_floats(pc, oc, "corner");
                }
                assert_eq!(i(&p["plate_type"]), i64::from(o.plate_type));
                assert_eq!(i(&p["channel_data_type"]), i64::from(o.channel_data_type));
                assert_eq!(p["channel_list"], serde_json::json!(o.channel_names));
            }
            DataDescription::Device(o) => {
                let p = &d["device_list"][0];
                assert_eq!(i(&p["id_num"]), i64::from(o.id));
                assert_eq!(p["name"], o.name.as_str());
                assert_eq!(p["serial_number"], o.serial.as_str());
                assert_eq!(i(&p["device_type"]), i64::from(o.device_type));
                assert_eq!(i(&p["channel_data_type"]), i64::from(o.channel_data_type));
                assert_eq!(p["channel_list"], serde_json::json!(o.channel_names));
            }
            DataDescription::Camera(o) => {
                let p = &d["camera_list"][0];
                assert_eq!(p["name"], o.name.as_str());
                assert_floats(&p["position"], &o.position_m, "camera position");
                assert_floats(&p["orientation"], &o.orientation_xyzw, "camera orientation");
            }
            DataDescription::Asset(o) => {
                let p = &d["asset_list"][0];
                assert_eq!(p["name"], o.name.as_str());
                assert_eq!(i(&p["assetType"]), i64::from(o.asset_type));
                assert_eq!(i(&p["assetID"]), i64::from(o.id));
                for (pb, ob) in list(&p["rigidbodyArray"]).iter().zip(&o.rigid_bodies) {
                    assert_rb_description(pb, ob, version);
                }
                for (pm, om) in list(&p["markerArray"]).iter().zip(&o.markers) {
                    assert_eq!(pm["name"], om.name.as_str());
                    assert_eq!(i(&pm["marker_id"]), i64::from(om.id));
                    assert_floats(&pm["position"], &om.position_m, "asset marker");
                    assert_floats(&pm["marker_size"], &[om.size_m], "asset marker size");
                    assert_eq!(i(&pm["marker_params"]), i64::from(om.params));
                }
            }
            DataDescription::Unknown { .. } => n -= 1,
        }
    }
    assert_eq!(d["data_order_dict"].as_object().unwrap().len(), n);
    let bodies: Vec<&RigidBodyDescription> = ours.rigid_bodies().collect();
    let py_bodies = list(&d["rigid_body_list"]);
    assert_eq!(py_bodies.len(), bodies.len());
    for (p, o) in py_bodies.iter().zip(bodies) {
        assert_rb_description(p, o, version);
    }
}

#[test]
fn natnetsdk_decodes_our_frames_and_model_definitions_for_every_version() {
    let mut datagrams = Vec::new();
    for v in Version::SUPPORTED {
        datagrams.push((v, encode(&Message::FrameOfData(full_frame(v, 77)), v)));
        datagrams.push((v, encode(&Message::ModelDef(full_model_definitions(v)), v)));
    }
    // The 4.0 frame once more, decoded by natnetsdk as 3.1 (same wire format, see the module docs).
    let frame_4_0 = encode(
        &Message::FrameOfData(full_frame(Version::V4_0, 77)),
        Version::V4_0,
    );
    assert_eq!(
        frame_4_0,
        encode(
            &Message::FrameOfData(full_frame(Version::V3_1, 77)),
            Version::V3_1
        )
    );
    datagrams.push((Version::V3_1, frame_4_0));
    // The §9 worked example.
    datagrams.push((
        Version::V4_1,
        encode(&Message::FrameOfData(worked_example_frame()), Version::V4_1),
    ));

    let py = natnetsdk(&datagrams);
    assert_eq!(py.len(), datagrams.len());
    assert_eq!(
        py[6]["decoded"]["asset_data"]["asset_list"]
            .as_array()
            .map(Vec::len),
        Some(1)
    );
    for (k, v) in Version::SUPPORTED.into_iter().enumerate() {
        let (frame, defs) = (&py[2 * k], &py[2 * k + 1]);
        if v == Version::V4_0 {
            // §11.1: natnetsdk wants a precision timestamp at 4.0 and runs out of bytes.
            assert!(
                frame["error"].is_string(),
                "natnetsdk now decodes 4.0 frames without the precision stamp: {frame}"
            );
        } else {
            assert_frame(frame, &full_frame(v, 77), v);
        }
        assert_model_definitions(defs, &full_model_definitions(v), v);
    }
    assert_frame(&py[8], &full_frame(Version::V4_0, 77), Version::V3_1);
    assert_frame(&py[9], &worked_example_frame(), Version::V4_1);
}

#[test]
fn natnetsdk_reads_our_server_info() {
    let info = ServerInfo {
        app_name: "quadtwin Motive emulator".into(),
        app_version: [3, 1, 2, 0],
        natnet_version: [4, 1, 0, 0],
        clock_hz: Some(10_000_000),
        data_port: 1511,
        multicast: true,
        multicast_group: DEFAULT_MULTICAST_GROUP,
    };
    let py = natnetsdk(&[(
        Version::V4_1,
        encode(&Message::ServerInfo(info), Version::V4_1),
    )]);
    let d = &py[0]["decoded"];
    assert!(py[0]["error"].is_null(), "{}", py[0]["error"]);
    assert_eq!(d["application_name"], "quadtwin Motive emulator");
    assert_eq!(d["server_version"], serde_json::json!([3, 1, 2, 0]));
    assert_eq!(d["natnet_version"], serde_json::json!([4, 1, 0, 0]));
    // natnetsdk reads the first 264 bytes only (no clock, port, multicast fields).
    assert_eq!(i(&py[0]["consumed"]), 264);
    assert_eq!(i(&py[0]["payload_len"]), 279);
}
