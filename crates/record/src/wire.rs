//! `/tf`'s message written straight to protobuf's wire format: the bytes prost's derived
//! `encode_raw` writes for a [`FrameTransforms`], without prost's per-field calls (every key
//! and length a varint pushed byte by byte, every nested message's length computed again at
//! each level). `/tf` is the largest per-tick message, one transform per link. The message's
//! length is computed first and its bytes stored into a buffer of that size. Fields are
//! written in tag order, and a proto3 scalar equal to its default is left out as prost leaves
//! it out (`0.0` and `-0.0` alike, since prost compares with `!=`; a NaN is written); an
//! optional message that is present is written even when empty. The tests compare the bytes
//! with prost's.

use foxglove::schemas::{FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3};
use prost::encoding::WireType::{self, LengthDelimited, SixtyFourBit, Varint};
use prost::encoding::encoded_len_varint as varint_len;

/// The key of field `tag` (below 16: one byte) with `wire_type`.
const fn key(tag: u8, wire_type: WireType) -> u8 {
    (tag << 3) | wire_type as u8
}

/// A cursor over the bytes a message takes, sized beforehand from the field lengths, so a
/// byte costs a store and a bounds check rather than a `Vec` push.
struct Cursor<'a> {
    out: &'a mut [u8],
    pos: usize,
}

impl Cursor<'_> {
    fn byte(&mut self, b: u8) {
        self.out[self.pos] = b;
        self.pos += 1;
    }

    fn bytes(&mut self, b: &[u8]) {
        self.out[self.pos..self.pos + b.len()].copy_from_slice(b);
        self.pos += b.len();
    }

    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.byte(((v & 0x7f) as u8) | 0x80);
            v >>= 7;
        }
        self.byte(v as u8);
    }

    fn delimited_header(&mut self, tag: u8, len: usize) {
        self.byte(key(tag, LengthDelimited));
        self.varint(len as u64);
    }

    fn double(&mut self, tag: u8, x: f64) {
        if x != 0.0 {
            self.byte(key(tag, SixtyFourBit));
            self.bytes(&x.to_le_bytes());
        }
    }

    fn uint32(&mut self, tag: u8, v: u32) {
        if v != 0 {
            self.byte(key(tag, Varint));
            self.varint(u64::from(v));
        }
    }

    fn string(&mut self, tag: u8, s: &str) {
        if !s.is_empty() {
            self.delimited_header(tag, s.len());
            self.bytes(s.as_bytes());
        }
    }
}

/// A nested message or string of `len` bytes: key, length, body.
fn delimited_len(len: usize) -> usize {
    1 + varint_len(len as u64) + len
}

fn double_len(x: f64) -> usize {
    if x != 0.0 { 9 } else { 0 }
}

fn uint32_len(v: u32) -> usize {
    if v != 0 {
        1 + varint_len(u64::from(v))
    } else {
        0
    }
}

fn string_len(s: &str) -> usize {
    if s.is_empty() {
        0
    } else {
        delimited_len(s.len())
    }
}

fn timestamp_len(t: &Timestamp) -> usize {
    uint32_len(t.sec()) + uint32_len(t.nsec())
}

fn vector3_len(v: &Vector3) -> usize {
    double_len(v.x) + double_len(v.y) + double_len(v.z)
}

fn quaternion_len(q: &Quaternion) -> usize {
    double_len(q.x) + double_len(q.y) + double_len(q.z) + double_len(q.w)
}

fn frame_transform_len(f: &FrameTransform) -> usize {
    f.timestamp
        .as_ref()
        .map_or(0, |t| delimited_len(timestamp_len(t)))
        + string_len(&f.parent_frame_id)
        + string_len(&f.child_frame_id)
        + f.translation
            .as_ref()
            .map_or(0, |v| delimited_len(vector3_len(v)))
        + f.rotation
            .as_ref()
            .map_or(0, |q| delimited_len(quaternion_len(q)))
}

/// Appends `m` to `buf` as protobuf, byte for byte as `prost::Message::encode_raw(m, buf)`.
pub(crate) fn encode_frame_transforms(m: &FrameTransforms, buf: &mut Vec<u8>) {
    let len: usize = m
        .transforms
        .iter()
        .map(|f| delimited_len(frame_transform_len(f)))
        .sum();
    let start = buf.len();
    buf.resize(start + len, 0);
    let mut w = Cursor {
        out: &mut buf[start..],
        pos: 0,
    };
    for f in &m.transforms {
        w.delimited_header(1, frame_transform_len(f));
        if let Some(t) = &f.timestamp {
            w.delimited_header(1, timestamp_len(t));
            w.uint32(1, t.sec());
            w.uint32(2, t.nsec());
        }
        w.string(2, &f.parent_frame_id);
        w.string(3, &f.child_frame_id);
        if let Some(v) = &f.translation {
            w.delimited_header(4, vector3_len(v));
            w.double(1, v.x);
            w.double(2, v.y);
            w.double(3, v.z);
        }
        if let Some(q) = &f.rotation {
            w.delimited_header(5, quaternion_len(q));
            w.double(1, q.x);
            w.double(2, q.y);
            w.double(3, q.z);
            w.double(4, q.w);
        }
    }
    debug_assert_eq!(w.pos, len, "the lengths computed first are those written");
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A xorshift's next state.
    fn next(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    /// A value that is often a special one: zeros of both signs, NaN, infinities, tiny and
    /// huge magnitudes, or an ordinary number.
    fn double(state: &mut u64) -> f64 {
        match next(state) % 10 {
            0 => 0.0,
            1 => -0.0,
            2 => f64::NAN,
            3 => f64::NEG_INFINITY,
            4 => f64::MIN_POSITIVE / 4.0,
            5 => 1e300,
            _ => (next(state) % 2_000_001) as f64 / 1e6 - 1.0,
        }
    }

    fn uint32(state: &mut u64) -> u32 {
        match next(state) % 4 {
            0 => 0,
            1 => u32::MAX,
            2 => (next(state) % 200) as u32,
            _ => next(state) as u32,
        }
    }

    /// Empty, short, or longer than 127 bytes (a two-byte length).
    fn string(state: &mut u64) -> String {
        let len = match next(state) % 4 {
            0 => 0,
            1 => 200,
            _ => (next(state) % 12) as usize,
        };
        (0..len)
            .map(|i| char::from(b'a' + (i % 26) as u8))
            .collect()
    }

    fn transform(state: &mut u64) -> FrameTransform {
        let some = |state: &mut u64| !next(state).is_multiple_of(5);
        FrameTransform {
            timestamp: some(state)
                .then(|| Timestamp::new(uint32(state), uint32(state) % 1_000_000_000)),
            parent_frame_id: string(state),
            child_frame_id: string(state),
            translation: some(state).then(|| Vector3 {
                x: double(state),
                y: double(state),
                z: double(state),
            }),
            rotation: some(state).then(|| Quaternion {
                x: double(state),
                y: double(state),
                z: double(state),
                w: double(state),
            }),
        }
    }

    /// 2,000 messages of 0 to 24 transforms, each field absent, default, special or
    /// ordinary: the same bytes as prost's, appended after what the buffer held.
    #[test]
    fn frame_transforms_are_encoded_as_prost_encodes_them() {
        let mut state = 0x2545_f491_4f6c_dd1d;
        let (mut ours, mut prost) = (vec![7u8], vec![7u8]);
        for _ in 0..2000 {
            let n = (next(&mut state) % 25) as usize;
            let m = FrameTransforms {
                transforms: (0..n).map(|_| transform(&mut state)).collect(),
            };
            ours.truncate(1);
            prost.truncate(1);
            encode_frame_transforms(&m, &mut ours);
            prost::Message::encode_raw(&m, &mut prost);
            assert_eq!(ours, prost);
        }
    }

    #[test]
    fn varint_lengths_are_prost_s() {
        for v in [
            0,
            1,
            127,
            128,
            16_383,
            16_384,
            u64::from(u32::MAX),
            u64::MAX,
        ] {
            assert_eq!(varint_len(v), prost::encoding::encoded_len_varint(v), "{v}");
            let mut buf = vec![0; varint_len(v)];
            let mut w = Cursor {
                out: &mut buf,
                pos: 0,
            };
            w.varint(v);
            assert_eq!(w.pos, buf.len());
            let mut expected = Vec::new();
            prost::encoding::encode_varint(v, &mut expected);
            assert_eq!(buf, expected, "{v}");
        }
    }
}
