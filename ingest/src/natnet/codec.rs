//! Sans-IO NatNet codec: [`parse`] one datagram into a [`Message`], [`encode`] a [`Message`]
//! into one datagram, for bitstreams 3.0, 3.1, 4.0 and 4.1.
//!
//! The layout follows `shared/natnet-protocol.md`; section numbers (§) below refer to it.
//! Every read is bounds-checked, every count is checked against the remaining bytes before
//! anything is allocated, 4.1 byte counts are verified against the bytes their items use, the
//! end-of-data tag must be 0 and nothing may follow the last field. [`parse`] never panics.
//!
//! Where the sources disagree (§11) this codec follows the C++ reference: the 8-byte precision
//! timestamp is written for ≥ 4.1 only. OptiTrack's Python client also reads it at 4.0; a 4.0
//! frame that carries it (8 bytes longer) is still read, the datagram length telling which form
//! it is.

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
    fn has_byte_counts(self) -> bool {
        self >= Self::V4_1
    }

    fn check_supported(self) -> Result<(), NatNetError> {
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

// ---------------------------------------------------------------------------------------------
// Reading

/// Bytes of one rigid-body record in frames (§7.4).
const RIGID_BODY_BYTES: usize = 38;
/// Bytes of one labeled-marker record (§7.7).
const LABELED_MARKER_BYTES: usize = 26;

/// A bounds-checked little-endian cursor. `base` is the offset of `buf[0]` in the datagram, so
/// errors report datagram offsets.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    base: usize,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8], base: usize) -> Self {
        Reader { buf, pos: 0, base }
    }

    fn offset(&self) -> usize {
        self.base + self.pos
    }

    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize, section: &'static str) -> Result<&'a [u8], NatNetError> {
        if n > self.remaining() {
            return Err(NatNetError::Truncated {
                section,
                offset: self.offset(),
                needed: n,
                remaining: self.remaining(),
            });
        }
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, section: &'static str) -> Result<[u8; N], NatNetError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, section)?);
        Ok(out)
    }

    fn u8(&mut self, s: &'static str) -> Result<u8, NatNetError> {
        Ok(self.array::<1>(s)?[0])
    }
    fn i16(&mut self, s: &'static str) -> Result<i16, NatNetError> {
        Ok(i16::from_le_bytes(self.array(s)?))
    }
    fn u16(&mut self, s: &'static str) -> Result<u16, NatNetError> {
        Ok(u16::from_le_bytes(self.array(s)?))
    }
    fn i32(&mut self, s: &'static str) -> Result<i32, NatNetError> {
        Ok(i32::from_le_bytes(self.array(s)?))
    }
    fn u32(&mut self, s: &'static str) -> Result<u32, NatNetError> {
        Ok(u32::from_le_bytes(self.array(s)?))
    }
    fn u64(&mut self, s: &'static str) -> Result<u64, NatNetError> {
        Ok(u64::from_le_bytes(self.array(s)?))
    }
    fn f32(&mut self, s: &'static str) -> Result<f32, NatNetError> {
        Ok(f32::from_le_bytes(self.array(s)?))
    }
    fn f64(&mut self, s: &'static str) -> Result<f64, NatNetError> {
        Ok(f64::from_le_bytes(self.array(s)?))
    }
    fn vec3(&mut self, s: &'static str) -> Result<[f32; 3], NatNetError> {
        Ok([self.f32(s)?, self.f32(s)?, self.f32(s)?])
    }
    fn vec4(&mut self, s: &'static str) -> Result<[f32; 4], NatNetError> {
        Ok([self.f32(s)?, self.f32(s)?, self.f32(s)?, self.f32(s)?])
    }

    /// A NUL-terminated string (lossy UTF-8).
    fn cstr(&mut self, section: &'static str) -> Result<String, NatNetError> {
        let rest = &self.buf[self.pos..];
        let Some(len) = rest.iter().position(|&b| b == 0) else {
            return Err(NatNetError::UnterminatedString {
                section,
                offset: self.offset(),
            });
        };
        let s = String::from_utf8_lossy(&rest[..len]).into_owned();
        self.pos += len + 1;
        Ok(s)
    }

    /// A fixed 256-byte NUL-padded name; a shorter remainder is taken whole (lenient, for
    /// short NAT_CONNECT payloads).
    fn name256(&mut self) -> String {
        let n = self.remaining().min(256);
        let field = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        let len = field.iter().position(|&b| b == 0).unwrap_or(field.len());
        String::from_utf8_lossy(&field[..len]).into_owned()
    }

    /// An `i32` count, checked to be ≥ 0 and to fit `min_item_bytes` per item in what remains.
    fn count(
        &mut self,
        section: &'static str,
        min_item_bytes: usize,
    ) -> Result<usize, NatNetError> {
        let offset = self.offset();
        let count = self.i32(section)?;
        let remaining = self.remaining();
        let fits = usize::try_from(count)
            .ok()
            .filter(|&n| n.saturating_mul(min_item_bytes) <= remaining);
        fits.ok_or(NatNetError::BadCount {
            section,
            offset,
            count,
            min_item_bytes,
            remaining,
        })
    }

    /// A 4.1 byte count, checked to fit; returns a reader over exactly those bytes.
    fn byte_counted(&mut self, section: &'static str) -> Result<Reader<'a>, NatNetError> {
        let offset = self.offset();
        let declared = self.i32(section)?;
        let remaining = self.remaining();
        let Some(len) = usize::try_from(declared).ok().filter(|&n| n <= remaining) else {
            return Err(NatNetError::ByteCountMismatch {
                section,
                offset,
                declared,
                detail: format!("only {remaining} bytes remain"),
            });
        };
        let base = self.offset();
        let bytes = self.take(len, section)?;
        Ok(Reader::new(bytes, base))
    }

    /// Checks a byte-counted sub-reader was used up exactly.
    fn finish_counted(
        &self,
        section: &'static str,
        count_offset: usize,
    ) -> Result<(), NatNetError> {
        if self.remaining() == 0 {
            Ok(())
        } else {
            Err(NatNetError::ByteCountMismatch {
                section,
                offset: count_offset,
                declared: i32::try_from(self.buf.len()).unwrap_or(i32::MAX),
                detail: format!("its items use {} bytes", self.pos),
            })
        }
    }

    fn array_of<T>(
        &mut self,
        n: usize,
        mut item: impl FnMut(&mut Self) -> Result<T, NatNetError>,
    ) -> Result<Vec<T>, NatNetError> {
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(item(self)?);
        }
        Ok(out)
    }
}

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
        3 => {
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
            DataDescription::ForcePlate(Box::new(ForcePlateDescription {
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
            }))
        }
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
        6 => {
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
            DataDescription::Asset(AssetDescription {
                name,
                asset_type,
                id,
                rigid_bodies,
                markers,
            })
        }
        _ => return Ok(None),
    }))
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

// ---------------------------------------------------------------------------------------------
// Writing

#[derive(Default)]
struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn i16(&mut self, v: i16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn u16(&mut self, v: u16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn floats(&mut self, v: &[f32]) {
        for &x in v {
            self.f32(x);
        }
    }
    fn len_i32(&mut self, n: usize) {
        self.i32(i32::try_from(n).unwrap_or(i32::MAX));
    }
    /// NUL-terminated; an interior NUL ends the string early on the wire.
    fn cstr(&mut self, s: &str) {
        let bytes = s.as_bytes();
        let len = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
        self.buf.extend_from_slice(&bytes[..len]);
        self.buf.push(0);
    }
    /// 256-byte NUL-padded field holding at most 255 bytes of `s`.
    fn name256(&mut self, s: &str) {
        let mut field = [0u8; 256];
        let bytes = s.as_bytes();
        let len = bytes
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(bytes.len())
            .min(255);
        field[..len].copy_from_slice(&bytes[..len]);
        self.buf.extend_from_slice(&field);
    }
    /// Writes a placeholder `i32` and returns where it is, for [`Writer::patch_byte_count`].
    fn placeholder(&mut self) -> usize {
        let at = self.buf.len();
        self.i32(0);
        at
    }
    /// Fills the placeholder at `at` with the number of bytes written after it.
    fn patch_byte_count(&mut self, at: usize) {
        let n = self.buf.len() - at - 4;
        let v = i32::try_from(n).unwrap_or(i32::MAX).to_le_bytes();
        self.buf[at..at + 4].copy_from_slice(&v);
    }
}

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
