//! The byte level of the NatNet codec: a bounds-checked little-endian reader that reports
//! datagram offsets, and the writer the encoder fills (§1: little-endian, no padding).

use crate::error::NatNetError;

/// A bounds-checked little-endian cursor. `base` is the offset of `buf[0]` in the datagram, so
/// errors report datagram offsets.
pub(super) struct Reader<'a> {
    pub(super) buf: &'a [u8],
    pub(super) pos: usize,
    pub(super) base: usize,
}

impl<'a> Reader<'a> {
    pub(super) fn new(buf: &'a [u8], base: usize) -> Self {
        Reader { buf, pos: 0, base }
    }

    pub(super) fn offset(&self) -> usize {
        self.base + self.pos
    }

    pub(super) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub(super) fn take(
        &mut self,
        n: usize,
        section: &'static str,
    ) -> Result<&'a [u8], NatNetError> {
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

    pub(super) fn array<const N: usize>(
        &mut self,
        section: &'static str,
    ) -> Result<[u8; N], NatNetError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, section)?);
        Ok(out)
    }

    pub(super) fn u8(&mut self, s: &'static str) -> Result<u8, NatNetError> {
        Ok(self.array::<1>(s)?[0])
    }
    pub(super) fn i16(&mut self, s: &'static str) -> Result<i16, NatNetError> {
        Ok(i16::from_le_bytes(self.array(s)?))
    }
    pub(super) fn u16(&mut self, s: &'static str) -> Result<u16, NatNetError> {
        Ok(u16::from_le_bytes(self.array(s)?))
    }
    pub(super) fn i32(&mut self, s: &'static str) -> Result<i32, NatNetError> {
        Ok(i32::from_le_bytes(self.array(s)?))
    }
    pub(super) fn u32(&mut self, s: &'static str) -> Result<u32, NatNetError> {
        Ok(u32::from_le_bytes(self.array(s)?))
    }
    pub(super) fn u64(&mut self, s: &'static str) -> Result<u64, NatNetError> {
        Ok(u64::from_le_bytes(self.array(s)?))
    }
    pub(super) fn f32(&mut self, s: &'static str) -> Result<f32, NatNetError> {
        Ok(f32::from_le_bytes(self.array(s)?))
    }
    pub(super) fn f64(&mut self, s: &'static str) -> Result<f64, NatNetError> {
        Ok(f64::from_le_bytes(self.array(s)?))
    }
    pub(super) fn vec3(&mut self, s: &'static str) -> Result<[f32; 3], NatNetError> {
        Ok([self.f32(s)?, self.f32(s)?, self.f32(s)?])
    }
    pub(super) fn vec4(&mut self, s: &'static str) -> Result<[f32; 4], NatNetError> {
        Ok([self.f32(s)?, self.f32(s)?, self.f32(s)?, self.f32(s)?])
    }

    /// A NUL-terminated string (lossy UTF-8).
    pub(super) fn cstr(&mut self, section: &'static str) -> Result<String, NatNetError> {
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
    pub(super) fn name256(&mut self) -> String {
        let n = self.remaining().min(256);
        let field = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        let len = field.iter().position(|&b| b == 0).unwrap_or(field.len());
        String::from_utf8_lossy(&field[..len]).into_owned()
    }

    /// An `i32` count, checked to be ≥ 0 and to fit `min_item_bytes` per item in what remains.
    pub(super) fn count(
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
    pub(super) fn byte_counted(
        &mut self,
        section: &'static str,
    ) -> Result<Reader<'a>, NatNetError> {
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
    pub(super) fn finish_counted(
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

    pub(super) fn array_of<T>(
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

#[derive(Default)]
pub(super) struct Writer {
    pub(super) buf: Vec<u8>,
}

impl Writer {
    pub(super) fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub(super) fn i16(&mut self, v: i16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u16(&mut self, v: u16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn i32(&mut self, v: i32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn floats(&mut self, v: &[f32]) {
        for &x in v {
            self.f32(x);
        }
    }
    pub(super) fn len_i32(&mut self, n: usize) {
        self.i32(i32::try_from(n).unwrap_or(i32::MAX));
    }
    /// NUL-terminated; an interior NUL ends the string early on the wire.
    pub(super) fn cstr(&mut self, s: &str) {
        let bytes = s.as_bytes();
        let len = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
        self.buf.extend_from_slice(&bytes[..len]);
        self.buf.push(0);
    }
    /// 256-byte NUL-padded field holding at most 255 bytes of `s`.
    pub(super) fn name256(&mut self, s: &str) {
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
    pub(super) fn placeholder(&mut self) -> usize {
        let at = self.buf.len();
        self.i32(0);
        at
    }
    /// Fills the placeholder at `at` with the number of bytes written after it.
    pub(super) fn patch_byte_count(&mut self, at: usize) {
        let n = self.buf.len() - at - 4;
        let v = i32::try_from(n).unwrap_or(i32::MAX).to_le_bytes();
        self.buf[at..at + 4].copy_from_slice(&v);
    }
}
