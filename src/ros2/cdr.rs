//! Plain CDR (XCDR1, little-endian), the serialization of ROS 2 messages in rosbag2's MCAP
//! files: a 4-byte encapsulation header (`00 01 00 00`), then the fields in order, each
//! primitive aligned to its size counted from the end of the header; strings are a `u32` length
//! (with the terminating NUL), the bytes and the NUL; sequences a `u32` count, then the items.

use std::fmt;

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// Why a payload does not decode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrError(pub String);

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The name of an encapsulation kind, for errors.
fn encapsulation_name(id: u16) -> &'static str {
    match id {
        0x0000 => "big-endian CDR",
        0x0002 | 0x0003 => "parameter-list CDR",
        0x0006..=0x000b => "XCDR2",
        _ => "an unknown encapsulation",
    }
}

/// A reader over one CDR payload.
pub struct Reader<'a> {
    body: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the encapsulation header: only little-endian plain CDR is read.
    pub fn new(payload: &'a [u8]) -> Result<Reader<'a>, CdrError> {
        if payload.len() < 4 {
            return Err(CdrError(format!("{} bytes: shorter than the CDR header", payload.len())));
        }
        let id = u16::from_be_bytes([payload[0], payload[1]]);
        if id != 0x0001 {
            let what = encapsulation_name(id);
            return Err(CdrError(format!(
                "{what} payload (encapsulation {id:#06x}); canopus reads little-endian plain CDR"
            )));
        }
        Ok(Reader { body: &payload[4..], pos: 0 })
    }

    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], CdrError> {
        let start = self.pos.div_ceil(align) * align;
        let end = start.checked_add(n).filter(|&e| e <= self.body.len());
        let end =
            end.ok_or_else(|| CdrError(format!("message ends at byte {} inside a field", self.body.len() + 4)))?;
        self.pos = end;
        Ok(&self.body[start..end])
    }

    /// One `uint8` (or `bool`).
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, 1)?[0])
    }
    /// One `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take(4, 4)?.try_into().expect("4 bytes")))
    }
    /// One `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(self.u32()? as i32)
    }
    /// One `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take(8, 8)?.try_into().expect("8 bytes")))
    }
    /// `N` consecutive `float64`s.
    pub fn f64s<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }
    /// A `string`.
    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.u32()? as usize;
        let bytes = self.take(n, 1)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| CdrError("a string is not UTF-8".into()))
    }
    /// A sequence's length, checked against the bytes left (each item at least `min_item` bytes).
    pub fn count(&mut self, min_item: usize) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        let left = self.body.len() - self.pos;
        if n.saturating_mul(min_item.max(1)) > left {
            return Err(CdrError(format!("a sequence of {n} items does not fit in the {left} bytes left")));
        }
        Ok(n)
    }
    /// A `uint8[]` sequence, borrowed.
    pub fn bytes(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.count(1)?;
        self.take(n, 1)
    }
}

/// A writer of one CDR payload (little-endian plain CDR).
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Writer { buf: CDR_LE.to_vec() }
    }
}

impl Writer {
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    /// One `uint8` (or `bool`).
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// One `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// One `int32`.
    pub fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }
    /// One `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// One `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Consecutive `float64`s.
    pub fn f64s(&mut self, v: &[f64]) {
        v.iter().for_each(|&x| self.f64(x));
    }
    /// A `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// The payload.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_round_trip_with_their_alignment() {
        let mut w = Writer::default();
        w.u8(7);
        w.f64(1.5);
        w.string("map");
        w.u32(3);
        w.f32(2.0);
        let bytes = w.finish();
        // u8 at 0, f64 at 8, string length at 16, "map\0" at 20, u32 at 24, f32 at 28.
        assert_eq!(bytes.len(), 4 + 32);
        let mut r = Reader::new(&bytes).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "map");
        assert_eq!(r.u32().unwrap(), 3);
        assert!(r.f64().is_err(), "reading past the end is an error");
    }

    #[test]
    fn big_endian_and_xcdr2_are_refused_by_name() {
        let e = Reader::new(&[0, 0, 0, 0, 1]).err().unwrap().0;
        assert!(e.contains("big-endian"), "{e}");
        let e = Reader::new(&[0, 7, 0, 0, 1]).err().unwrap().0;
        assert!(e.contains("XCDR2"), "{e}");
        let mut r = Reader::new(&[0, 1, 0, 0, 255, 255, 255, 255]).unwrap();
        assert!(r.count(1).unwrap_err().0.contains("does not fit"));
    }
}
