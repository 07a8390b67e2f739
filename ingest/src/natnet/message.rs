//! NatNet messages, as the sans-IO codec reads ([`super::parse()`]) and writes
//! ([`super::encode()`]) them, for bitstreams 3.0, 3.1, 4.0 and 4.1.
//!
//! The layout follows `docs/natnet-protocol.md`; section numbers (§) below refer to it.

use std::net::Ipv4Addr;

use crate::error::NatNetError;

/// A NatNet bitstream version, compared lexicographically (major, then minor).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Version {
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
}

impl Version {
    /// Bitstream 3.0 (Motive 2.0).
    pub const V3_0: Version = Version::new(3, 0);
    /// Bitstream 3.1 (Motive 2.1 – 2.3).
    pub const V3_1: Version = Version::new(3, 1);
    /// Bitstream 4.0 (Motive 3.0).
    pub const V4_0: Version = Version::new(4, 0);
    /// Bitstream 4.1 (Motive 3.1).
    pub const V4_1: Version = Version::new(4, 1);
    /// Every version this codec decodes and encodes, oldest first.
    pub const SUPPORTED: [Version; 4] = [Self::V3_0, Self::V3_1, Self::V4_0, Self::V4_1];

    /// A version from its two numbers.
    pub const fn new(major: u8, minor: u8) -> Self {
        Version { major, minor }
    }

    /// Whether frames and model definitions of this version can be decoded (3.0 – 4.1).
    pub fn is_supported(self) -> bool {
        self >= Self::V3_0 && self <= Self::V4_1
    }

    /// 4.1 and later carry per-section byte counts, assets and the precision timestamp.
    pub(super) fn has_byte_counts(self) -> bool {
        self >= Self::V4_1
    }

    pub(super) fn check_supported(self) -> Result<(), NatNetError> {
        if self.is_supported() {
            Ok(())
        } else {
            Err(NatNetError::UnsupportedVersion {
                major: self.major,
                minor: self.minor,
            })
        }
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}

/// Message ids (§2).
pub mod message_id {
    /// NAT_CONNECT.
    pub const CONNECT: u16 = 0;
    /// NAT_SERVERINFO.
    pub const SERVERINFO: u16 = 1;
    /// NAT_REQUEST.
    pub const REQUEST: u16 = 2;
    /// NAT_RESPONSE.
    pub const RESPONSE: u16 = 3;
    /// NAT_REQUEST_MODELDEF.
    pub const REQUEST_MODELDEF: u16 = 4;
    /// NAT_MODELDEF.
    pub const MODELDEF: u16 = 5;
    /// NAT_REQUEST_FRAMEOFDATA.
    pub const REQUEST_FRAMEOFDATA: u16 = 6;
    /// NAT_FRAMEOFDATA.
    pub const FRAMEOFDATA: u16 = 7;
    /// NAT_MESSAGESTRING.
    pub const MESSAGESTRING: u16 = 8;
    /// NAT_DISCONNECT.
    pub const DISCONNECT: u16 = 9;
    /// NAT_KEEPALIVE.
    pub const KEEPALIVE: u16 = 10;
    /// NAT_DISCONNECTBYTIMEOUT.
    pub const DISCONNECTBYTIMEOUT: u16 = 11;
    /// NAT_ECHOREQUEST.
    pub const ECHOREQUEST: u16 = 12;
    /// NAT_ECHORESPONSE.
    pub const ECHORESPONSE: u16 = 13;
    /// NAT_DISCOVERY.
    pub const DISCOVERY: u16 = 14;
    /// NAT_UNRECOGNIZED_REQUEST.
    pub const UNRECOGNIZED_REQUEST: u16 = 100;
}

/// Largest payload a header can describe.
pub const MAX_PAYLOAD_BYTES: usize = u16::MAX as usize;

/// One NatNet message (one datagram).
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// 0, NAT_CONNECT.
    Connect(ConnectRequest),
    /// 1, NAT_SERVERINFO.
    ServerInfo(ServerInfo),
    /// 2, NAT_REQUEST: command text such as `FrameRate` or `Bitstream,4.1`.
    Request(String),
    /// 3, NAT_RESPONSE.
    Response(Response),
    /// 4, NAT_REQUEST_MODELDEF.
    RequestModelDef,
    /// 5, NAT_MODELDEF.
    ModelDef(ModelDefinitions),
    /// 6, NAT_REQUEST_FRAMEOFDATA.
    RequestFrameOfData,
    /// 7, NAT_FRAMEOFDATA.
    FrameOfData(FrameOfData),
    /// 8, NAT_MESSAGESTRING.
    MessageString(String),
    /// 9, NAT_DISCONNECT.
    Disconnect,
    /// 10, NAT_KEEPALIVE.
    KeepAlive,
    /// 11, NAT_DISCONNECTBYTIMEOUT (SDK-internal).
    DisconnectByTimeout,
    /// 12, NAT_ECHOREQUEST: the payload, undecoded.
    EchoRequest(Vec<u8>),
    /// 13, NAT_ECHORESPONSE: the payload, undecoded.
    EchoResponse(Vec<u8>),
    /// 14, NAT_DISCOVERY: the payload, undecoded.
    Discovery(Vec<u8>),
    /// 100, NAT_UNRECOGNIZED_REQUEST.
    UnrecognizedRequest,
    /// Any other id: not an error, clients ignore it (§2). Encodes with an empty payload.
    Unknown {
        /// The message id.
        id: u16,
    },
}

impl Message {
    /// The message id this message is sent with.
    pub fn id(&self) -> u16 {
        use message_id::*;
        match self {
            Message::Connect(_) => CONNECT,
            Message::ServerInfo(_) => SERVERINFO,
            Message::Request(_) => REQUEST,
            Message::Response(_) => RESPONSE,
            Message::RequestModelDef => REQUEST_MODELDEF,
            Message::ModelDef(_) => MODELDEF,
            Message::RequestFrameOfData => REQUEST_FRAMEOFDATA,
            Message::FrameOfData(_) => FRAMEOFDATA,
            Message::MessageString(_) => MESSAGESTRING,
            Message::Disconnect => DISCONNECT,
            Message::KeepAlive => KEEPALIVE,
            Message::DisconnectByTimeout => DISCONNECTBYTIMEOUT,
            Message::EchoRequest(_) => ECHOREQUEST,
            Message::EchoResponse(_) => ECHORESPONSE,
            Message::Discovery(_) => DISCOVERY,
            Message::UnrecognizedRequest => UNRECOGNIZED_REQUEST,
            Message::Unknown { id } => *id,
        }
    }
}

/// NAT_CONNECT payload (§4.1). Shorter payloads (e.g. a bare `"Ping\0"`) parse with the
/// missing fields zero.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ConnectRequest {
    /// Client application name (at most 255 bytes are sent).
    pub client_name: String,
    /// Client application version (major, minor, build, revision).
    pub client_version: [u8; 4],
    /// Client NatNet version.
    pub client_natnet_version: [u8; 4],
    /// Connection option `subscribedDataOnly`.
    pub subscribed_data_only: bool,
    /// Requested bitstream (major, minor, build, revision); all zero = server default.
    pub requested_bitstream: [u8; 4],
}

/// NAT_SERVERINFO payload (§4.2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServerInfo {
    /// Server application name, e.g. `Motive` (at most 255 bytes are sent).
    pub app_name: String,
    /// Server application version.
    pub app_version: [u8; 4],
    /// NatNet bitstream version (major, minor, build, revision): the version to decode with.
    pub natnet_version: [u8; 4],
    /// High-resolution clock frequency of the host (ticks per second). `None` for a 264-byte
    /// payload (NatNet < 3.0), which also has no data port, multicast flag or group; those are
    /// then 0, `false` and 0.0.0.0, and are not encoded.
    pub clock_hz: Option<u64>,
    /// The data port.
    pub data_port: u16,
    /// Whether the server streams multicast.
    pub multicast: bool,
    /// The multicast group.
    pub multicast_group: Ipv4Addr,
}

impl ServerInfo {
    /// The bitstream version announced (`natnet_version[0..2]`).
    pub fn bitstream(&self) -> Version {
        Version::new(self.natnet_version[0], self.natnet_version[1])
    }
}

/// NAT_RESPONSE payload (§5). A 4-byte payload cannot tell an `i32` from an `f32`: it parses as
/// [`Response::Status`]; [`Response::value_f32`] reads the same bits as a float.
#[derive(Debug, Clone, PartialEq)]
pub enum Response {
    /// `i32` status: 0 = OK.
    Status(i32),
    /// `f32` value of a query such as `FrameRate`.
    Value(f32),
    /// Text reply, e.g. `Bitstream,4.1`.
    Text(String),
}

impl Response {
    /// The 4-byte reply read as an `i32` status.
    pub fn status(&self) -> Option<i32> {
        match self {
            Response::Status(s) => Some(*s),
            Response::Value(v) => Some(i32::from_le_bytes(v.to_le_bytes())),
            Response::Text(_) => None,
        }
    }

    /// The 4-byte reply read as an `f32` value.
    pub fn value_f32(&self) -> Option<f32> {
        match self {
            Response::Status(s) => Some(f32::from_le_bytes(s.to_le_bytes())),
            Response::Value(v) => Some(*v),
            Response::Text(_) => None,
        }
    }
}

/// NAT_MODELDEF payload: the data descriptions (§6).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelDefinitions {
    /// The datasets, in message order.
    pub datasets: Vec<DataDescription>,
}

impl ModelDefinitions {
    /// Model definitions with one rigid-body dataset per body.
    pub fn from_rigid_bodies(bodies: impl IntoIterator<Item = RigidBodyDescription>) -> Self {
        ModelDefinitions {
            datasets: bodies.into_iter().map(DataDescription::RigidBody).collect(),
        }
    }

    /// The top-level rigid-body descriptions (not skeleton bones or asset bodies).
    pub fn rigid_bodies(&self) -> impl Iterator<Item = &RigidBodyDescription> {
        self.datasets.iter().filter_map(|d| match d {
            DataDescription::RigidBody(rb) => Some(rb),
            _ => None,
        })
    }
}

/// One dataset of a model definition (§6).
#[derive(Debug, Clone, PartialEq)]
pub enum DataDescription {
    /// Type 0.
    MarkerSet(MarkerSetDescription),
    /// Type 1.
    RigidBody(RigidBodyDescription),
    /// Type 2.
    Skeleton(SkeletonDescription),
    /// Type 3.
    ForcePlate(Box<ForcePlateDescription>),
    /// Type 4.
    Device(DeviceDescription),
    /// Type 5.
    Camera(CameraDescription),
    /// Type 6.
    Asset(AssetDescription),
    /// A type this codec does not know, skipped by its 4.1 byte count (below 4.1 an unknown
    /// type is an error).
    Unknown {
        /// The dataset type.
        kind: i32,
        /// The dataset body, undecoded.
        body: Vec<u8>,
    },
}

/// Marker set description (type 0).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MarkerSetDescription {
    /// Marker set name.
    pub name: String,
    /// Marker names.
    pub marker_names: Vec<String>,
}

/// Rigid-body description (type 1).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyDescription {
    /// Asset name.
    pub name: String,
    /// Streaming id, the id used in frames.
    pub id: i32,
    /// Parent id; −1 = no parent.
    pub parent_id: i32,
    /// Position offset from the parent, metres.
    pub offset_m: [f32; 3],
    /// The body's markers (≥ 3.0).
    pub markers: Vec<RigidBodyMarkerDescription>,
}

impl RigidBodyDescription {
    /// A body with no parent, no offset and no markers.
    pub fn new(name: impl Into<String>, id: i32) -> Self {
        RigidBodyDescription {
            name: name.into(),
            id,
            parent_id: -1,
            offset_m: [0.0; 3],
            markers: Vec::new(),
        }
    }
}

/// A marker of a rigid-body description.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RigidBodyMarkerDescription {
    /// Position in body coordinates, metres.
    pub position_m: [f32; 3],
    /// Active label; 0 = none.
    pub active_label: i32,
    /// Marker name (≥ 4.0; empty below).
    pub name: String,
}

/// Skeleton description (type 2).
#[derive(Debug, Clone, PartialEq)]
pub struct SkeletonDescription {
    /// Skeleton name.
    pub name: String,
    /// Skeleton id.
    pub id: i32,
    /// The bones, each laid out as a rigid-body description.
    pub bones: Vec<RigidBodyDescription>,
}

/// Force plate description (type 3).
#[derive(Debug, Clone, PartialEq)]
pub struct ForcePlateDescription {
    /// Plate id.
    pub id: i32,
    /// Serial number.
    pub serial: String,
    /// Width, metres.
    pub width_m: f32,
    /// Length, metres.
    pub length_m: f32,
    /// Electrical centre offset, metres.
    pub origin_m: [f32; 3],
    /// 12×12 calibration matrix, row-major.
    pub calibration_matrix: [[f32; 12]; 12],
    /// The four corners, xyz each, metres.
    pub corners_m: [[f32; 3]; 4],
    /// Plate type.
    pub plate_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channel_names: Vec<String>,
}

/// Device description (type 4).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DeviceDescription {
    /// Device id.
    pub id: i32,
    /// Device name.
    pub name: String,
    /// Serial number.
    pub serial: String,
    /// Device type.
    pub device_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channel_names: Vec<String>,
}

/// Camera description (type 5).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraDescription {
    /// Camera name.
    pub name: String,
    /// Position, metres.
    pub position_m: [f32; 3],
    /// Orientation (qx, qy, qz, qw).
    pub orientation_xyzw: [f32; 4],
}

/// Asset description (type 6, ≥ 4.1).
#[derive(Debug, Clone, PartialEq)]
pub struct AssetDescription {
    /// Asset name.
    pub name: String,
    /// Asset type.
    pub asset_type: i32,
    /// Asset id.
    pub id: i32,
    /// Rigid bodies of the asset.
    pub rigid_bodies: Vec<RigidBodyDescription>,
    /// Markers of the asset.
    pub markers: Vec<AssetMarkerDescription>,
}

/// A marker of an asset description.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AssetMarkerDescription {
    /// Marker name.
    pub name: String,
    /// Marker id.
    pub id: i32,
    /// Position, metres.
    pub position_m: [f32; 3],
    /// Marker size, metres.
    pub size_m: f32,
    /// Marker params.
    pub params: i16,
}

/// NAT_FRAMEOFDATA payload: one mocap frame (§7), every section and the suffix.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameOfData {
    /// Frame number.
    pub frame_number: i32,
    /// Marker sets (§7.2).
    pub marker_sets: Vec<MarkerSet>,
    /// Legacy unlabeled markers, world positions in metres (§7.3).
    pub legacy_markers: Vec<[f32; 3]>,
    /// Rigid bodies (§7.4).
    pub rigid_bodies: Vec<RigidBody>,
    /// Skeletons (§7.5).
    pub skeletons: Vec<Skeleton>,
    /// Assets (§7.6, ≥ 4.1; not encoded below, parsed as empty).
    pub assets: Vec<Asset>,
    /// Labeled markers (§7.7).
    pub labeled_markers: Vec<LabeledMarker>,
    /// Force plates (§7.7).
    pub force_plates: Vec<AnalogData>,
    /// Devices (§7.7).
    pub devices: Vec<AnalogData>,
    /// SMPTE timecode, hours<<24 | minutes<<16 | seconds<<8 | frames.
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_subframe: u32,
    /// Motive's frame clock, seconds.
    pub timestamp_s: f64,
    /// Camera mid-exposure, host clock ticks.
    pub camera_mid_exposure_ticks: u64,
    /// Camera data received, host clock ticks.
    pub camera_data_received_ticks: u64,
    /// Transmit, host clock ticks.
    pub transmit_ticks: u64,
    /// Precision (PTP/eSync) timestamp, whole seconds (≥ 4.1; 0 below, except a 4.0 frame
    /// that carries one, see the module docs; never encoded below 4.1).
    pub precision_timestamp_s: u32,
    /// Precision timestamp, fraction of a second (≥ 4.1; 0 below).
    pub precision_timestamp_fraction: u32,
    /// Frame params (§7.9).
    pub params: FrameParams,
}

/// Frame params bits (§7.9).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameParams(pub i16);

impl FrameParams {
    /// Bit 0x01: Motive is recording.
    pub const RECORDING: i16 = 0x01;
    /// Bit 0x02: the tracked-model list changed; re-request the model definitions.
    pub const MODELS_CHANGED: i16 = 0x02;

    /// Whether Motive is recording.
    pub fn recording(self) -> bool {
        self.0 & Self::RECORDING != 0
    }

    /// Whether the tracked-model list changed.
    pub fn models_changed(self) -> bool {
        self.0 & Self::MODELS_CHANGED != 0
    }
}

/// A named marker set of a frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerSet {
    /// Marker set name.
    pub name: String,
    /// World positions, metres.
    pub positions_m: Vec<[f32; 3]>,
}

/// A rigid body of a frame (§7.4), 38 bytes on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RigidBody {
    /// Streaming id.
    pub id: i32,
    /// Position in the world, metres.
    pub position: [f32; 3],
    /// Orientation (qx, qy, qz, qw), rotating body into world coordinates.
    pub orientation_xyzw: [f32; 4],
    /// Mean marker error, metres.
    pub mean_error_m: f32,
    /// Params bit 0x01: the body was solved in this frame.
    pub tracking_valid: bool,
}

/// A skeleton of a frame (§7.5).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Skeleton {
    /// Skeleton id.
    pub id: i32,
    /// Bones; a bone's id is `(skeleton_id << 16) | bone_id`.
    pub bones: Vec<RigidBody>,
}

/// An asset of a frame (§7.6).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Asset {
    /// Asset id.
    pub id: i32,
    /// Rigid bodies of the asset.
    pub rigid_bodies: Vec<RigidBody>,
    /// Markers of the asset (same record as labeled markers).
    pub markers: Vec<LabeledMarker>,
}

/// A labeled marker (§7.7), 26 bytes on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LabeledMarker {
    /// Marker id (model id << 16 | marker index for legacy assets).
    pub id: i32,
    /// World position, metres.
    pub position_m: [f32; 3],
    /// Marker size, metres.
    pub size_m: f32,
    /// Params bits (0x01 occluded, 0x02 point-cloud solved, …).
    pub params: i16,
    /// Residual, metres.
    pub residual_m: f32,
}

/// A force plate or device of a frame (§7.7): channels of subframe samples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AnalogData {
    /// Plate or device id.
    pub id: i32,
    /// Per channel, the samples of this frame's subframes.
    pub channels: Vec<Vec<f32>>,
}
