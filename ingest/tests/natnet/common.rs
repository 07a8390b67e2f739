use proptest::collection::vec;
use proptest::prelude::*;
use quadtwin_ingest::natnet::*;
use std::net::Ipv4Addr;

pub fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_ ]{0,12}"
}

pub fn f() -> impl Strategy<Value = f32> {
    -1000.0f32..1000.0
}

pub fn v3() -> impl Strategy<Value = [f32; 3]> {
    [f(), f(), f()]
}

pub fn v4() -> impl Strategy<Value = [f32; 4]> {
    [f(), f(), f(), f()]
}

pub fn rigid_body() -> impl Strategy<Value = RigidBody> {
    (any::<i32>(), v3(), v4(), 0.0f32..0.01, any::<bool>()).prop_map(
        |(id, position, orientation_xyzw, mean_error_m, tracking_valid)| RigidBody {
            id,
            position,
            orientation_xyzw,
            mean_error_m,
            tracking_valid,
        },
    )
}

pub fn labeled_marker() -> impl Strategy<Value = LabeledMarker> {
    (any::<i32>(), v3(), 0.0f32..0.05, any::<i16>(), 0.0f32..0.01).prop_map(
        |(id, position_m, size_m, params, residual_m)| LabeledMarker {
            id,
            position_m,
            size_m,
            params,
            residual_m,
        },
    )
}

pub fn analog() -> impl Strategy<Value = AnalogData> {
    (any::<i32>(), vec(vec(f(), 0..4), 0..4)).prop_map(|(id, channels)| AnalogData { id, channels })
}

/// Any frame that `version` can carry (assets and precision stamps only for ≥ 4.1).
pub fn frame(version: Version) -> impl Strategy<Value = FrameOfData> {
    let v41 = version >= Version::V4_1;
    let sections = (
        any::<i32>(),
        vec((name(), vec(v3(), 0..4)), 0..3),
        vec(v3(), 0..3),
        vec(rigid_body(), 0..5),
        vec((any::<i32>(), vec(rigid_body(), 0..3)), 0..3),
        vec(
            (
                any::<i32>(),
                vec(rigid_body(), 0..3),
                vec(labeled_marker(), 0..3),
            ),
            0..3,
        ),
        vec(labeled_marker(), 0..4),
        vec(analog(), 0..3),
        vec(analog(), 0..3),
    );
    let suffix = (
        any::<u32>(),
        any::<u32>(),
        0.0f64..1e6,
        any::<[u64; 3]>(),
        any::<[u32; 2]>(),
        any::<i16>(),
    );
    (sections, suffix).prop_map(move |(s, x)| FrameOfData {
        frame_number: s.0,
        marker_sets: s
            .1
            .into_iter()
            .map(|(name, positions_m)| MarkerSet { name, positions_m })
            .collect(),
        legacy_markers: s.2,
        rigid_bodies: s.3,
        skeletons: s
            .4
            .into_iter()
            .map(|(id, bones)| Skeleton { id, bones })
            .collect(),
        assets: if v41 {
            s.5.into_iter()
                .map(|(id, rigid_bodies, markers)| Asset {
                    id,
                    rigid_bodies,
                    markers,
                })
                .collect()
        } else {
            Vec::new()
        },
        labeled_markers: s.6,
        force_plates: s.7,
        devices: s.8,
        timecode: x.0,
        timecode_subframe: x.1,
        timestamp_s: x.2,
        camera_mid_exposure_ticks: x.3[0],
        camera_data_received_ticks: x.3[1],
        transmit_ticks: x.3[2],
        precision_timestamp_s: if v41 { x.4[0] } else { 0 },
        precision_timestamp_fraction: if v41 { x.4[1] } else { 0 },
        params: FrameParams(x.5),
    })
}

pub fn rigid_body_description(version: Version) -> impl Strategy<Value = RigidBodyDescription> {
    let named = version >= Version::V4_0;
    (
        name(),
        any::<i32>(),
        any::<i32>(),
        v3(),
        vec((v3(), any::<i32>(), name()), 0..4),
    )
        .prop_map(
            move |(name, id, parent_id, offset_m, markers)| RigidBodyDescription {
                name,
                id,
                parent_id,
                offset_m,
                markers: markers
                    .into_iter()
                    .map(
                        |(position_m, active_label, name)| RigidBodyMarkerDescription {
                            position_m,
                            active_label,
                            name: if named { name } else { String::new() },
                        },
                    )
                    .collect(),
            },
        )
}

pub fn data_description(version: Version) -> impl Strategy<Value = DataDescription> {
    let rb = move || rigid_body_description(version);
    prop_oneof![
        (name(), vec(name(), 0..4)).prop_map(|(name, marker_names)| {
            DataDescription::MarkerSet(MarkerSetDescription { name, marker_names })
        }),
        rb().prop_map(DataDescription::RigidBody),
        (name(), any::<i32>(), vec(rb(), 0..3)).prop_map(|(name, id, bones)| {
            DataDescription::Skeleton(SkeletonDescription { name, id, bones })
        }),
        (
            any::<i32>(),
            name(),
            f(),
            f(),
            v3(),
            f(),
            v3(),
            any::<[i32; 2]>(),
            vec(name(), 0..4)
        )
            .prop_map(
                |(id, serial, w, l, origin_m, c, corner, t, channel_names)| {
                    let mut calibration_matrix = [[0f32; 12]; 12];
                    for (i, row) in calibration_matrix.iter_mut().enumerate() {
                        for (j, v) in row.iter_mut().enumerate() {
                            *v = c + (i * 12 + j) as f32;
                        }
                    }
                    DataDescription::ForcePlate(Box::new(ForcePlateDescription {
                        id,
                        serial,
                        width_m: w,
                        length_m: l,
                        origin_m,
                        calibration_matrix,
                        corners_m: [corner, [corner[0], 0.0, 1.0], [0.0; 3], [-1.0, 2.0, 3.0]],
                        plate_type: t[0],
                        channel_data_type: t[1],
                        channel_names,
                    }))
                }
            ),
        (
            any::<i32>(),
            name(),
            name(),
            any::<[i32; 2]>(),
            vec(name(), 0..4)
        )
            .prop_map(|(id, name, serial, t, channel_names)| {
                DataDescription::Device(DeviceDescription {
                    id,
                    name,
                    serial,
                    device_type: t[0],
                    channel_data_type: t[1],
                    channel_names,
                })
            }),
        (name(), v3(), v4()).prop_map(|(name, position_m, orientation_xyzw)| {
            DataDescription::Camera(CameraDescription {
                name,
                position_m,
                orientation_xyzw,
            })
        }),
        (
            name(),
            any::<[i32; 2]>(),
            vec(rb(), 0..3),
            vec((name(), any::<i32>(), v3(), f(), any::<i16>()), 0..3)
        )
            .prop_map(|(name, t, rigid_bodies, markers)| {
                DataDescription::Asset(AssetDescription {
                    name,
                    asset_type: t[0],
                    id: t[1],
                    rigid_bodies,
                    markers: markers
                        .into_iter()
                        .map(
                            |(name, id, position_m, size_m, params)| AssetMarkerDescription {
                                name,
                                id,
                                position_m,
                                size_m,
                                params,
                            },
                        )
                        .collect(),
                })
            }),
    ]
}

pub fn model_definitions(version: Version) -> impl Strategy<Value = ModelDefinitions> {
    let unknown = version >= Version::V4_1;
    (
        vec(data_description(version), 0..5),
        proptest::option::of((7i32..1000, vec(any::<u8>(), 0..16))),
    )
        .prop_map(move |(mut datasets, extra)| {
            // Unknown types can only be framed with a 4.1 byte count.
            if let (true, Some((kind, body))) = (unknown, extra) {
                datasets.push(DataDescription::Unknown { kind, body });
            }
            ModelDefinitions { datasets }
        })
}

pub fn server_info() -> impl Strategy<Value = ServerInfo> {
    (
        name(),
        any::<[u8; 4]>(),
        any::<[u8; 4]>(),
        proptest::option::of((any::<u64>(), any::<u16>(), any::<bool>(), any::<[u8; 4]>())),
    )
        .prop_map(
            |(app_name, app_version, natnet_version, extra)| match extra {
                Some((hz, port, multicast, group)) => ServerInfo {
                    app_name,
                    app_version,
                    natnet_version,
                    clock_hz: Some(hz),
                    data_port: port,
                    multicast,
                    multicast_group: Ipv4Addr::from(group),
                },
                None => ServerInfo {
                    app_name,
                    app_version,
                    natnet_version,
                    clock_hz: None,
                    data_port: 0,
                    multicast: false,
                    multicast_group: Ipv4Addr::UNSPECIFIED,
                },
            },
        )
}

/// Every message kind; frames and model definitions for `version`.
pub fn message(version: Version) -> impl Strategy<Value = Message> {
    prop_oneof![
        (
            name(),
            any::<[u8; 4]>(),
            any::<[u8; 4]>(),
            any::<bool>(),
            any::<[u8; 4]>()
        )
            .prop_map(
                |(client_name, a, b, s, r)| Message::Connect(ConnectRequest {
                    client_name,
                    client_version: a,
                    client_natnet_version: b,
                    subscribed_data_only: s,
                    requested_bitstream: r,
                })
            ),
        server_info().prop_map(Message::ServerInfo),
        name().prop_map(Message::Request),
        any::<i32>().prop_map(|s| Message::Response(Response::Status(s))),
        name().prop_map(|t| Message::Response(Response::Text(t))),
        Just(Message::RequestModelDef),
        model_definitions(version).prop_map(Message::ModelDef),
        Just(Message::RequestFrameOfData),
        frame(version).prop_map(Message::FrameOfData),
        name().prop_map(Message::MessageString),
        Just(Message::Disconnect),
        Just(Message::KeepAlive),
        Just(Message::DisconnectByTimeout),
        vec(any::<u8>(), 0..16).prop_map(Message::EchoRequest),
        vec(any::<u8>(), 0..16).prop_map(Message::EchoResponse),
        vec(any::<u8>(), 0..16).prop_map(Message::Discovery),
        Just(Message::UnrecognizedRequest),
        (15u16..100).prop_map(|id| Message::Unknown { id }),
        (101u16..=u16::MAX).prop_map(|id| Message::Unknown { id }),
    ]
}

/// The §9 example: frame 1234, two bodies.
pub fn worked_example_frame() -> FrameOfData {
    FrameOfData {
        frame_number: 1234,
        rigid_bodies: vec![
            RigidBody {
                id: 1,
                position: [0.5, 1.25, -0.75],
                orientation_xyzw: [0.0, 0.707_106_77, 0.0, 0.707_106_77],
                mean_error_m: 0.0002,
                tracking_valid: true,
            },
            RigidBody {
                id: 2,
                position: [-1.0, 0.5, 2.0],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                mean_error_m: 0.0,
                tracking_valid: false,
            },
        ],
        timestamp_s: 10.275,
        camera_mid_exposure_ticks: 102_710_000,
        camera_data_received_ticks: 102_730_000,
        transmit_ticks: 102_750_000,
        ..FrameOfData::default()
    }
}

/// A frame with something in every section (assets only where the version has them).
pub fn full_frame(version: Version, frame_number: i32) -> FrameOfData {
    let body = |id: i32, k: f32| RigidBody {
        id,
        position: [k, 2.0 * k, -k],
        orientation_xyzw: [0.0, 0.0, 0.382_683_43, 0.923_879_5],
        mean_error_m: 0.000_25,
        tracking_valid: id % 2 == 1,
    };
    let marker = |id: i32| LabeledMarker {
        id,
        position_m: [0.1 * id as f32, 0.2, 0.3],
        size_m: 0.014,
        params: 0x22,
        residual_m: 0.0003,
    };
    FrameOfData {
        frame_number,
        marker_sets: vec![
            MarkerSet {
                name: "uav1".into(),
                positions_m: vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]],
            },
            MarkerSet {
                name: "all".into(),
                positions_m: vec![[1.0, 2.0, 3.0]],
            },
        ],
        legacy_markers: vec![[7.0, 8.0, 9.0]],
        rigid_bodies: vec![body(1, 0.5), body(2, -1.5), body(3, 2.25)],
        skeletons: vec![Skeleton {
            id: 7,
            bones: vec![body((7 << 16) | 1, 0.1), body((7 << 16) | 2, 0.2)],
        }],
        assets: if version >= Version::V4_1 {
            vec![Asset {
                id: 40,
                rigid_bodies: vec![body(41, 0.3)],
                markers: vec![marker(42), marker(43)],
            }]
        } else {
            Vec::new()
        },
        labeled_markers: vec![marker(1), marker(2), marker(3)],
        force_plates: vec![AnalogData {
            id: 5,
            channels: vec![vec![1.0, 2.0], vec![3.0, 4.0], vec![]],
        }],
        devices: vec![AnalogData {
            id: 6,
            channels: vec![vec![0.5]],
        }],
        timecode: (1 << 24) | (2 << 16) | (3 << 8) | 4,
        timecode_subframe: 1,
        timestamp_s: 12.5 + f64::from(frame_number) / 240.0,
        camera_mid_exposure_ticks: 125_000_000,
        camera_data_received_ticks: 125_020_000,
        transmit_ticks: 125_050_000,
        precision_timestamp_s: if version >= Version::V4_1 {
            1_700_000_000
        } else {
            0
        },
        precision_timestamp_fraction: if version >= Version::V4_1 { 123_456 } else { 0 },
        params: FrameParams(FrameParams::RECORDING),
    }
}

/// Model definitions with every dataset type for `version`.
pub fn full_model_definitions(version: Version) -> ModelDefinitions {
    let rb = |name: &str, id: i32| RigidBodyDescription {
        markers: vec![
            RigidBodyMarkerDescription {
                position_m: [0.05, 0.0, 0.0],
                active_label: 0,
                name: if version >= Version::V4_0 {
                    format!("{name}_m1")
                } else {
                    String::new()
                },
            },
            RigidBodyMarkerDescription {
                position_m: [0.0, 0.0, 0.05],
                active_label: 3,
                name: if version >= Version::V4_0 {
                    format!("{name}_m2")
                } else {
                    String::new()
                },
            },
        ],
        offset_m: [0.0, 0.01, 0.0],
        ..RigidBodyDescription::new(name, id)
    };
    let mut datasets = vec![
        DataDescription::MarkerSet(MarkerSetDescription {
            name: "uav1".into(),
            marker_names: vec!["a".into(), "b".into()],
        }),
        DataDescription::RigidBody(rb("uav1", 1)),
        DataDescription::RigidBody(rb("uav2", 2)),
        DataDescription::RigidBody(rb("uav3", 3)),
        DataDescription::Skeleton(SkeletonDescription {
            name: "pilot".into(),
            id: 7,
            bones: vec![rb("hip", 1), rb("spine", 2)],
        }),
        DataDescription::ForcePlate(Box::new(ForcePlateDescription {
            id: 5,
            serial: "FP-1".into(),
            width_m: 0.6,
            length_m: 0.4,
            origin_m: [0.0, -0.04, 0.0],
            calibration_matrix: [[0.5; 12]; 12],
            corners_m: [
                [0.3, 0.0, 0.2],
                [-0.3, 0.0, 0.2],
                [-0.3, 0.0, -0.2],
                [0.3, 0.0, -0.2],
            ],
            plate_type: 1,
            channel_data_type: 2,
            channel_names: vec!["Fx".into(), "Fy".into(), "Fz".into()],
        })),
        DataDescription::Device(DeviceDescription {
            id: 6,
            name: "daq".into(),
            serial: "D-9".into(),
            device_type: 2,
            channel_data_type: 1,
            channel_names: vec!["ch0".into()],
        }),
        DataDescription::Camera(CameraDescription {
            name: "cam1".into(),
            position_m: [1.0, 2.5, 3.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        }),
    ];
    if version >= Version::V4_1 {
        datasets.push(DataDescription::Asset(AssetDescription {
            name: "trained".into(),
            asset_type: 1,
            id: 40,
            rigid_bodies: vec![rb("part", 41)],
            markers: vec![AssetMarkerDescription {
                name: "tm1".into(),
                id: 42,
                position_m: [0.1, 0.2, 0.3],
                size_m: 0.012,
                params: 1,
            }],
        }));
    }
    ModelDefinitions { datasets }
}
