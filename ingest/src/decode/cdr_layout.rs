//! Layout pre-validation of ROS 2 CDR messages: every length is checked against the bytes
//! present before the `cdr` crate sees the message (it would allocate whatever length a
//! garbage field claims), then the message is deserialized ([`decode_cdr`]).

use serde::de::DeserializeOwned;

use crate::error::{IngestError, Result};

/// One field of a CDR layout, as far as bounds checking needs to know it.
#[derive(Debug, Clone, Copy)]
pub(super) enum Field {
    /// `builtin_interfaces/Time`: int32 + uint32, 4-aligned.
    Time,
    /// `string`: uint32 length (NUL included), bytes, NUL; 4-aligned.
    Str,
    /// `n` consecutive float64s, 8-aligned (Point, Quaternion, covariances …).
    F64s(usize),
    /// A sequence: uint32 count, then the elements.
    Seq(&'static [Field]),
}

use Field::{F64s, Seq, Str};

/// Pose = Point (3) + Quaternion (4).
pub(super) const POSE_F64S: usize = 7;
pub(super) const TRANSFORM_STAMPED: &[Field] = &[Field::Time, Str, Str, F64s(POSE_F64S)];
pub(super) const TF_MESSAGE: &[Field] = &[Seq(TRANSFORM_STAMPED)];
/// header, child_frame_id, pose (7) + covariance (36), twist (6) + covariance (36).
pub(super) const ODOMETRY: &[Field] = &[Field::Time, Str, Str, F64s(POSE_F64S + 36 + 6 + 36)];
/// header, pose (7) + covariance (36).
pub(super) const POSE_WITH_COVARIANCE_STAMPED: &[Field] = &[Field::Time, Str, F64s(POSE_F64S + 36)];
pub(super) const NAMED_POSE: &[Field] = &[Str, F64s(POSE_F64S)];
pub(super) const NAMED_POSE_ARRAY: &[Field] = &[Field::Time, Str, Seq(NAMED_POSE)];
pub(super) const NAMED_POSE_V2: &[Field] = &[Str, F64s(POSE_F64S + 6)];
pub(super) const NAMED_POSE_ARRAY_V2: &[Field] = &[Field::Time, Str, Seq(NAMED_POSE_V2)];

/// header, quaternion (4).
pub(super) const QUATERNION_STAMPED: &[Field] = &[Field::Time, Str, F64s(4)];
/// header, vector (3).
pub(super) const VECTOR3_STAMPED: &[Field] = &[Field::Time, Str, F64s(3)];
/// header, orientation (4) + covariance (9), angular velocity (3) + covariance (9), linear
/// acceleration (3) + covariance (9).
pub(super) const IMU: &[Field] = &[Field::Time, Str, F64s(4 + 9 + 3 + 9 + 3 + 9)];

const ENCAPSULATION_LEN: usize = 4;
/// Bytes allowed after the last field: alignment and DDS payload padding.
const MAX_TRAILING_PADDING: usize = 7;

/// Checks `bytes` against `layout`, then deserializes them as `message_type`.
pub(super) fn decode_cdr<T: DeserializeOwned>(
    bytes: &[u8],
    layout: &[Field],
    message_type: &'static str,
) -> Result<T> {
    check_layout(bytes, layout)?;
    cdr::deserialize(bytes).map_err(|source| IngestError::Cdr {
        message_type,
        source,
    })
}

/// Walks `layout` over `bytes`, checking the encapsulation header, every length against the
/// bytes that remain, every string's NUL, and that at most a few padding bytes follow.
fn check_layout(bytes: &[u8], layout: &[Field]) -> Result<()> {
    let encapsulation = bytes
        .get(..ENCAPSULATION_LEN)
        .ok_or(IngestError::Truncated {
            offset: 0,
            needed: ENCAPSULATION_LEN,
            len: bytes.len(),
        })?;
    if encapsulation[..2] != [0x00, 0x01] {
        return Err(IngestError::UnsupportedEncapsulation {
            found: [encapsulation[0], encapsulation[1]],
        });
    }
    let mut walker = Walker {
        bytes,
        pos: ENCAPSULATION_LEN,
    };
    walker.walk(layout)?;
    let extra = bytes.len().saturating_sub(walker.pos);
    if extra > MAX_TRAILING_PADDING {
        return Err(IngestError::TrailingBytes {
            offset: walker.pos,
            extra,
        });
    }
    Ok(())
}

struct Walker<'a> {
    bytes: &'a [u8],
    /// Offset from the start of the message (encapsulation header included).
    pos: usize,
}

impl Walker<'_> {
    /// Skips padding: CDR alignment counts from the end of the encapsulation header.
    fn align(&mut self, n: usize) {
        let rel = self.pos - ENCAPSULATION_LEN;
        self.pos = ENCAPSULATION_LEN + rel.next_multiple_of(n);
    }

    fn take(&mut self, n: usize) -> Result<&[u8]> {
        let slice = self
            .pos
            .checked_add(n)
            .and_then(|end| self.bytes.get(self.pos..end))
            .ok_or(IngestError::Truncated {
                offset: self.pos,
                needed: n,
                len: self.bytes.len(),
            })?;
        self.pos += n;
        Ok(slice)
    }

    fn u32(&mut self) -> Result<u32> {
        self.align(4);
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn walk(&mut self, fields: &[Field]) -> Result<()> {
        for field in fields {
            match *field {
                Field::Time => {
                    self.align(4);
                    self.take(8)?;
                }
                Str => {
                    self.align(4);
                    let offset = self.pos;
                    let length = self.u32()?;
                    let len = usize::try_from(length).unwrap_or(usize::MAX);
                    let string = self.take(len)?;
                    if string.last() != Some(&0) {
                        return Err(IngestError::UnterminatedString { offset, length });
                    }
                }
                F64s(n) => {
                    self.align(8);
                    self.take(8 * n)?;
                }
                Seq(element) => {
                    self.align(4);
                    let offset = self.pos;
                    let count = self.u32()?;
                    let min_element_len = min_len(element).max(1);
                    let remaining = self.bytes.len().saturating_sub(self.pos);
                    let count_usize = usize::try_from(count).unwrap_or(usize::MAX);
                    if count_usize.saturating_mul(min_element_len) > remaining {
                        return Err(IngestError::SequenceTooLong {
                            offset,
                            count,
                            min_element_len,
                            remaining,
                        });
                    }
                    for _ in 0..count {
                        self.walk(element)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Smallest encoded size of `fields`, padding not counted.
fn min_len(fields: &[Field]) -> usize {
    fields
        .iter()
        .map(|f| match f {
            Field::Time => 8,
            Str => 5,
            F64s(n) => 8 * n,
            Seq(_) => 4,
        })
        .sum()
}
