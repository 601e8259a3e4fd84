//! The largest per-tick messages written straight to protobuf's wire format: the bytes prost's
//! derived `encode_raw` writes for a [`FrameTransforms`] (`/tf`, one transform per link), a
//! [`ControlTasks`], a [`ControlDistances`] and a [`ControlPriority`], without prost's
//! per-field calls (every key and length a varint pushed byte by byte, every nested message's
//! length computed again at each level). A message's length is computed first and its bytes
//! stored into a buffer of that size. Fields are written in tag order, and a proto3 scalar
//! equal to its default is left out as prost leaves it out (`0.0` and `-0.0` alike, since
//! prost compares with `!=`; a NaN is written; an empty string; `false`; 0); an optional field
//! that is present is written whatever its value, an optional message even when empty; every
//! element of a repeated string or message is written, empty or not; a packed repeated double
//! is left out when it has no element. The tests compare the bytes with prost's.

use crate::messages::{
    ControlDistances, ControlPoint, ControlPriority, ControlTasks, MatrixRow, Signal, StackEntry,
    Task, Vec3,
};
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
            self.element(tag, s);
        }
    }

    /// A string written even when empty: an element of a repeated string.
    fn element(&mut self, tag: u8, s: &str) {
        self.delimited_header(tag, s.len());
        self.bytes(s.as_bytes());
    }

    fn optional_double(&mut self, tag: u8, x: Option<f64>) {
        if let Some(x) = x {
            self.byte(key(tag, SixtyFourBit));
            self.bytes(&x.to_le_bytes());
        }
    }

    fn bool(&mut self, tag: u8, b: bool) {
        if b {
            self.byte(key(tag, Varint));
            self.byte(1);
        }
    }

    fn sint32(&mut self, tag: u8, v: i32) {
        if v != 0 {
            self.byte(key(tag, Varint));
            self.varint(zigzag(v));
        }
    }

    /// A packed repeated double: key, length, the values; nothing when there is none.
    fn doubles(&mut self, tag: u8, xs: &[f64]) {
        if !xs.is_empty() {
            self.delimited_header(tag, 8 * xs.len());
            for x in xs {
                self.bytes(&x.to_le_bytes());
            }
        }
    }

    fn timestamp(&mut self, tag: u8, t: &Option<Timestamp>) {
        if let Some(t) = t {
            self.delimited_header(tag, timestamp_len(t));
            self.uint32(1, t.sec());
            self.uint32(2, t.nsec());
        }
    }

    fn vec3(&mut self, tag: u8, v: &Option<Vec3>) {
        if let Some(v) = v {
            self.delimited_header(tag, vec3_len(v));
            self.double(1, v.x);
            self.double(2, v.y);
            self.double(3, v.z);
        }
    }
}

/// protobuf's sint32: the sign in the lowest bit.
fn zigzag(v: i32) -> u64 {
    u64::from(((v << 1) ^ (v >> 31)) as u32)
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

fn timestamp_field_len(t: &Option<Timestamp>) -> usize {
    t.as_ref().map_or(0, |t| delimited_len(timestamp_len(t)))
}

fn optional_double_len(x: Option<f64>) -> usize {
    if x.is_some() { 9 } else { 0 }
}

fn bool_len(b: bool) -> usize {
    if b { 2 } else { 0 }
}

fn sint32_len(v: i32) -> usize {
    if v != 0 { 1 + varint_len(zigzag(v)) } else { 0 }
}

fn doubles_len(xs: &[f64]) -> usize {
    if xs.is_empty() {
        0
    } else {
        delimited_len(8 * xs.len())
    }
}

/// A repeated string: every element, empty or not.
fn strings_len(ss: &[String]) -> usize {
    ss.iter().map(|s| delimited_len(s.len())).sum()
}

fn vec3_len(v: &Vec3) -> usize {
    double_len(v.x) + double_len(v.y) + double_len(v.z)
}

fn vec3_field_len(v: &Option<Vec3>) -> usize {
    v.as_ref().map_or(0, |v| delimited_len(vec3_len(v)))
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
    encode_sized(buf, len, |w| {
        for f in &m.transforms {
            frame_transform(w, f);
        }
    });
}

fn frame_transform(w: &mut Cursor, f: &FrameTransform) {
    {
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
}

/// Appends the `len` bytes `write` writes to `buf`.
fn encode_sized(buf: &mut Vec<u8>, len: usize, write: impl FnOnce(&mut Cursor)) {
    let start = buf.len();
    buf.resize(start + len, 0);
    let mut w = Cursor {
        out: &mut buf[start..],
        pos: 0,
    };
    write(&mut w);
    debug_assert_eq!(w.pos, len, "the lengths computed first are those written");
}

fn signal_len(s: &Signal) -> usize {
    string_len(&s.name) + doubles_len(&s.values)
}

fn task_len(t: &Task) -> usize {
    string_len(&t.name)
        + string_len(&t.kind)
        + uint32_len(t.dims)
        + bool_len(t.in_stack)
        + sint32_len(t.rank)
        + string_len(&t.region)
        + optional_double_len(t.cost)
        + double_len(t.error)
        + double_len(t.residual)
        + string_len(&t.state)
        + string_len(&t.unit)
        + t.signals
            .iter()
            .map(|s| delimited_len(signal_len(s)))
            .sum::<usize>()
        + double_len(t.scale)
}

/// Appends `m` to `buf` as protobuf, byte for byte as `prost::Message::encode_raw(m, buf)`.
pub(crate) fn encode_control_tasks(m: &ControlTasks, buf: &mut Vec<u8>) {
    let len = timestamp_field_len(&m.timestamp)
        + m.tasks
            .iter()
            .map(|t| delimited_len(task_len(t)))
            .sum::<usize>();
    encode_sized(buf, len, |w| {
        w.timestamp(1, &m.timestamp);
        for t in &m.tasks {
            w.delimited_header(2, task_len(t));
            w.string(1, &t.name);
            w.string(2, &t.kind);
            w.uint32(3, t.dims);
            w.bool(4, t.in_stack);
            w.sint32(5, t.rank);
            w.string(6, &t.region);
            w.optional_double(7, t.cost);
            w.double(8, t.error);
            w.double(9, t.residual);
            w.string(10, &t.state);
            w.string(11, &t.unit);
            for s in &t.signals {
                w.delimited_header(12, signal_len(s));
                w.string(1, &s.name);
                w.doubles(2, &s.values);
            }
            w.double(13, t.scale);
        }
    });
}

fn control_point_len(p: &ControlPoint) -> usize {
    string_len(&p.name)
        + vec3_field_len(&p.position)
        + optional_double_len(p.distance)
        + string_len(&p.nearest)
        + sint32_len(p.nearest_index)
        + vec3_field_len(&p.closest)
        + string_len(&p.region)
}

/// Appends `m` to `buf` as protobuf, byte for byte as `prost::Message::encode_raw(m, buf)`.
pub(crate) fn encode_control_distances(m: &ControlDistances, buf: &mut Vec<u8>) {
    let len = timestamp_field_len(&m.timestamp)
        + double_len(m.critical)
        + double_len(m.dangerous)
        + m.points
            .iter()
            .map(|p| delimited_len(control_point_len(p)))
            .sum::<usize>()
        + optional_double_len(m.min_distance);
    encode_sized(buf, len, |w| {
        w.timestamp(1, &m.timestamp);
        w.double(2, m.critical);
        w.double(3, m.dangerous);
        for p in &m.points {
            w.delimited_header(4, control_point_len(p));
            w.string(1, &p.name);
            w.vec3(2, &p.position);
            w.optional_double(3, p.distance);
            w.string(4, &p.nearest);
            w.sint32(5, p.nearest_index);
            w.vec3(6, &p.closest);
            w.string(7, &p.region);
        }
        w.optional_double(5, m.min_distance);
    });
}

fn stack_entry_len(e: &StackEntry) -> usize {
    string_len(&e.name) + string_len(&e.state) + uint32_len(e.dims)
}

fn matrix_row_len(r: &MatrixRow) -> usize {
    doubles_len(&r.values)
}

/// Appends `m` to `buf` as protobuf, byte for byte as `prost::Message::encode_raw(m, buf)`.
pub(crate) fn encode_control_priority(m: &ControlPriority, buf: &mut Vec<u8>) {
    let len = timestamp_field_len(&m.timestamp)
        + strings_len(&m.order)
        + string_len(&m.order_text)
        + bool_len(m.order_changed)
        + m.stack
            .iter()
            .map(|e| delimited_len(stack_entry_len(e)))
            .sum::<usize>()
        + m.f
            .iter()
            .map(|r| delimited_len(matrix_row_len(r)))
            .sum::<usize>()
        + strings_len(&m.row_tasks)
        + double_len(m.transition);
    encode_sized(buf, len, |w| {
        w.timestamp(1, &m.timestamp);
        for s in &m.order {
            w.element(2, s);
        }
        w.string(3, &m.order_text);
        w.bool(4, m.order_changed);
        for e in &m.stack {
            w.delimited_header(5, stack_entry_len(e));
            w.string(1, &e.name);
            w.string(2, &e.state);
            w.uint32(3, e.dims);
        }
        for r in &m.f {
            w.delimited_header(6, matrix_row_len(r));
            w.doubles(1, &r.values);
        }
        for s in &m.row_tasks {
            w.element(7, s);
        }
        w.double(8, m.transition);
    });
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

    fn some(state: &mut u64) -> bool {
        !next(state).is_multiple_of(5)
    }

    fn optional_double(state: &mut u64) -> Option<f64> {
        some(state).then(|| double(state))
    }

    fn boolean(state: &mut u64) -> bool {
        next(state).is_multiple_of(2)
    }

    /// Zero, the extremes (a ten-byte varint for a negative int32 in prost's int32, five here
    /// as sint32), small values of both signs.
    fn sint32(state: &mut u64) -> i32 {
        match next(state) % 5 {
            0 => 0,
            1 => i32::MIN,
            2 => i32::MAX,
            3 => (next(state) % 300) as i32 - 150,
            _ => next(state) as i32,
        }
    }

    /// 0 to `max` values, often more than 16 (a two-byte packed length), now and then 2,100
    /// (three bytes).
    fn doubles(state: &mut u64, max: u64) -> Vec<f64> {
        let n = if next(state).is_multiple_of(50) {
            2100
        } else {
            next(state) % (max + 1)
        };
        (0..n).map(|_| double(state)).collect()
    }

    fn strings(state: &mut u64) -> Vec<String> {
        let n = next(state) % 6;
        (0..n).map(|_| string(state)).collect()
    }

    fn stamp(state: &mut u64) -> Option<Timestamp> {
        some(state).then(|| Timestamp::new(uint32(state), uint32(state) % 1_000_000_000))
    }

    fn vec3(state: &mut u64) -> Option<Vec3> {
        some(state).then(|| Vec3 {
            x: double(state),
            y: double(state),
            z: double(state),
        })
    }

    fn task(state: &mut u64) -> Task {
        Task {
            name: string(state),
            kind: string(state),
            dims: uint32(state),
            in_stack: boolean(state),
            rank: sint32(state),
            region: string(state),
            cost: optional_double(state),
            error: double(state),
            residual: double(state),
            state: string(state),
            unit: string(state),
            signals: (0..next(state) % 5)
                .map(|_| Signal {
                    name: string(state),
                    values: doubles(state, 20),
                })
                .collect(),
            scale: double(state),
        }
    }

    fn point(state: &mut u64) -> ControlPoint {
        ControlPoint {
            name: string(state),
            position: vec3(state),
            distance: optional_double(state),
            nearest: string(state),
            nearest_index: sint32(state),
            closest: vec3(state),
            region: string(state),
        }
    }

    fn priority(state: &mut u64) -> ControlPriority {
        ControlPriority {
            timestamp: stamp(state),
            order: strings(state),
            order_text: string(state),
            order_changed: boolean(state),
            stack: (0..next(state) % 6)
                .map(|_| StackEntry {
                    name: string(state),
                    state: string(state),
                    dims: uint32(state),
                })
                .collect(),
            f: (0..next(state) % 8)
                .map(|_| MatrixRow {
                    values: doubles(state, 20),
                })
                .collect(),
            row_tasks: strings(state),
            transition: double(state),
        }
    }

    /// 2,000 random messages made by `make`: `ours` gives prost's bytes, appended after what
    /// the buffer held; the longest is longer than `longest_above` bytes.
    fn assert_encoded_as_prost<M: prost::Message + std::fmt::Debug>(
        seed: u64,
        longest_above: usize,
        make: impl Fn(&mut u64) -> M,
        ours: impl Fn(&M, &mut Vec<u8>),
    ) {
        let mut state = seed;
        let (mut a, mut b) = (vec![7u8], vec![7u8]);
        let mut longest = 0;
        for _ in 0..2000 {
            let m = make(&mut state);
            a.truncate(1);
            b.truncate(1);
            ours(&m, &mut a);
            m.encode_raw(&mut b);
            assert_eq!(a, b, "{m:?}");
            longest = longest.max(b.len());
        }
        assert!(
            longest > longest_above,
            "the longest message has {longest} bytes"
        );
    }

    /// Tasks with every field absent, default, special or ordinary, long names and signals
    /// (two- and three-byte lengths), up to 24 tasks; the longest message beyond 16 KiB.
    #[test]
    fn control_tasks_are_encoded_as_prost_encodes_them() {
        assert_encoded_as_prost(
            0x9e37_79b9_7f4a_7c15,
            1 << 14,
            |state| ControlTasks {
                timestamp: stamp(state),
                tasks: (0..next(state) % 25).map(|_| task(state)).collect(),
            },
            encode_control_tasks,
        );
    }

    #[test]
    fn control_distances_are_encoded_as_prost_encodes_them() {
        assert_encoded_as_prost(
            0xd1b5_4a32_d192_ed03,
            1 << 12,
            |state| ControlDistances {
                timestamp: stamp(state),
                critical: double(state),
                dangerous: double(state),
                points: (0..next(state) % 60).map(|_| point(state)).collect(),
                min_distance: optional_double(state),
            },
            encode_control_distances,
        );
    }

    #[test]
    fn control_priority_is_encoded_as_prost_encodes_it() {
        assert_encoded_as_prost(
            0x2545_f491_4f6c_dd1d,
            1 << 14,
            priority,
            encode_control_priority,
        );
    }

    #[test]
    fn sint32_is_prost_s() {
        for v in [0, 1, -1, 63, -64, 64, -65, i32::MAX, i32::MIN] {
            let mut ours = vec![0; sint32_len(v)];
            let mut w = Cursor {
                out: &mut ours,
                pos: 0,
            };
            w.sint32(1, v);
            assert_eq!(w.pos, ours.len());
            let mut expected = Vec::new();
            prost::encoding::sint32::encode(1, &v, &mut expected);
            if v == 0 {
                expected.clear();
            }
            assert_eq!(ours, expected, "{v}");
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
