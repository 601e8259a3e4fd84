//! The Jacobians of the fixed-size path on SSE2 lanes, two joints at a time: pair k
//! of [`JointLanes`] is joints 2k and 2k + 1. A column is nalgebra's
//! `axis.cross(&(p - origin))`, (ay dz - az dy, az dx - ax dz, ax dy - ay dx) with
//! d = p - origin: the same products and differences in the same order as the general path's
//! `linear_column`, so the same bits (a NaN's sign aside). A joint that does not move the point
//! gives the general path's `Vector3::zeros()`: a stored +0, or a lane and-ed with a zero mask.

use super::lanes::lo;
use crate::data::JointLanes;
use nalgebra::Vector3;
use std::arch::x86_64::{
    __m128d, _mm_add_pd, _mm_and_pd, _mm_load_pd, _mm_loadu_pd, _mm_mul_pd, _mm_set1_pd,
    _mm_shuffle_pd, _mm_storeu_pd, _mm_sub_pd, _mm_unpackhi_pd, _mm_unpacklo_pd,
};

/// The three coordinates of a vector for two joints (or one vector in both lanes).
#[derive(Clone, Copy)]
struct Pair {
    x: __m128d,
    y: __m128d,
    z: __m128d,
}

#[inline]
#[target_feature(enable = "sse2")]
fn broadcast(v: &Vector3<f64>) -> Pair {
    Pair {
        x: _mm_set1_pd(v.x),
        y: _mm_set1_pd(v.y),
        z: _mm_set1_pd(v.z),
    }
}

/// Lanes 2k and 2k + 1 of `coordinate`.
#[inline]
#[target_feature(enable = "sse2")]
fn load(coordinate: &[f64; JointLanes::JOINTS], k: usize) -> __m128d {
    let pair: &[f64; 2] = coordinate[2 * k..2 * k + 2].try_into().expect("2");
    // SAFETY: two f64 from a `[f64; 2]` at an even index of an array at a 16-byte aligned
    // offset of `JointLanes` (16-byte aligned), so 16-byte aligned.
    unsafe { _mm_load_pd(pair.as_ptr()) }
}

#[inline]
#[target_feature(enable = "sse2")]
fn load3(coordinates: &[[f64; JointLanes::JOINTS]; 3], k: usize) -> Pair {
    Pair {
        x: load(&coordinates[0], k),
        y: load(&coordinates[1], k),
        z: load(&coordinates[2], k),
    }
}

/// The columns of joints 2k and 2k + 1 at the point `p` (broadcast).
#[inline]
#[target_feature(enable = "sse2")]
fn columns(lanes: &JointLanes, k: usize, p: &Pair) -> Pair {
    let a = load3(&lanes.axis, k);
    let o = load3(&lanes.origin, k);
    let (dx, dy, dz) = (
        _mm_sub_pd(p.x, o.x),
        _mm_sub_pd(p.y, o.y),
        _mm_sub_pd(p.z, o.z),
    );
    Pair {
        x: _mm_sub_pd(_mm_mul_pd(a.y, dz), _mm_mul_pd(a.z, dy)),
        y: _mm_sub_pd(_mm_mul_pd(a.z, dx), _mm_mul_pd(a.x, dz)),
        z: _mm_sub_pd(_mm_mul_pd(a.x, dy), _mm_mul_pd(a.y, dx)),
    }
}

#[inline]
#[target_feature(enable = "sse2")]
fn store(out: &mut [f64; 2], v: __m128d) {
    // SAFETY: two f64 into a `[f64; 2]`.
    unsafe { _mm_storeu_pd(out.as_mut_ptr(), v) }
}

/// [`crate::point_jacobian_world`] on the lanes: columns 0..`moved_by` at `p`, zero columns
/// after them, into `out`, the 3 x n Jacobian's column-major slice.
///
/// Panics if `moved_by` is more than the lanes' joints or `out`'s columns.
#[inline]
#[target_feature(enable = "sse2")]
pub(super) fn point_columns(
    lanes: &JointLanes,
    moved_by: usize,
    p: &Vector3<f64>,
    out: &mut [f64],
) {
    let (columns_out, _) = out.as_chunks_mut::<3>();
    assert!(moved_by <= JointLanes::JOINTS && moved_by <= columns_out.len());
    let (moving, still) = columns_out.split_at_mut(moved_by);
    let p = broadcast(p);
    let (pairs, tail) = moving.as_chunks_mut::<2>();
    for (k, pair) in pairs.iter_mut().enumerate() {
        let c = columns(lanes, k, &p);
        // (x0, y0), (z0, x1), (y1, z1)
        let [first, middle, last] = pair.as_flattened_mut().as_chunks_mut::<2>().0 else {
            unreachable!("two columns are three pairs of entries")
        };
        store(first, _mm_unpacklo_pd(c.x, c.y));
        store(middle, _mm_shuffle_pd::<0b10>(c.z, c.x));
        store(last, _mm_unpackhi_pd(c.y, c.z));
    }
    if let [column] = tail {
        let c = columns(lanes, pairs.len(), &p);
        *column = [lo(c.x), lo(c.y), lo(c.z)];
    }
    still.fill([0.0; 3]);
}

/// [`crate::frame_jacobian`] on the lanes: columns [a_j × (p - o_j); a_j] for joints
/// 0..`moved_by`, zero columns after them, into `out`, the 6 x n Jacobian's column-major slice.
///
/// Panics if `moved_by` is more than the lanes' joints or `out`'s columns.
#[inline]
#[target_feature(enable = "sse2")]
pub(super) fn frame_columns(
    lanes: &JointLanes,
    moved_by: usize,
    p: &Vector3<f64>,
    out: &mut [f64],
) {
    let (columns_out, _) = out.as_chunks_mut::<6>();
    assert!(moved_by <= JointLanes::JOINTS && moved_by <= columns_out.len());
    let (moving, still) = columns_out.split_at_mut(moved_by);
    let p = broadcast(p);
    let (pairs, tail) = moving.as_chunks_mut::<2>();
    for (k, pair) in pairs.iter_mut().enumerate() {
        let c = columns(lanes, k, &p);
        let a = load3(&lanes.axis, k);
        let [x0y0, z0ax0, ay0az0, x1y1, z1ax1, ay1az1] =
            pair.as_flattened_mut().as_chunks_mut::<2>().0
        else {
            unreachable!("two columns are six pairs of entries")
        };
        store(x0y0, _mm_unpacklo_pd(c.x, c.y));
        store(z0ax0, _mm_unpacklo_pd(c.z, a.x));
        store(ay0az0, _mm_unpacklo_pd(a.y, a.z));
        store(x1y1, _mm_unpackhi_pd(c.x, c.y));
        store(z1ax1, _mm_unpackhi_pd(c.z, a.x));
        store(ay1az1, _mm_unpackhi_pd(a.y, a.z));
    }
    if let [column] = tail {
        let k = pairs.len();
        let (c, a) = (columns(lanes, k, &p), load3(&lanes.axis, k));
        *column = [lo(c.x), lo(c.y), lo(c.z), lo(a.x), lo(a.y), lo(a.z)];
    }
    still.fill([0.0; 6]);
}

/// All ones in the first [`JointLanes::JOINTS`] entries, zero in the others: lanes (2k, 2k + 1)
/// of a mask that keeps joints `0..m` start at entry JOINTS - m + 2k.
static PREFIX: [f64; 2 * JointLanes::JOINTS] = {
    let mut prefix = [0.0; 2 * JointLanes::JOINTS];
    let mut i = 0;
    while i < JointLanes::JOINTS {
        prefix[i] = f64::from_bits(u64::MAX);
        i += 1;
    }
    prefix
};

/// Keeps the lanes of joints 2k, 2k + 1 below `m` and zeroes (+0) the others.
#[inline]
#[target_feature(enable = "sse2")]
fn below(v: &Pair, m: usize, k: usize) -> Pair {
    debug_assert!(m <= JointLanes::JOINTS && 2 * k + 1 < JointLanes::JOINTS);
    let start = JointLanes::JOINTS + 2 * k - m;
    // SAFETY: two f64 of PREFIX: m <= JOINTS (asserted by the callers) and 2k + 1 < JOINTS (a
    // pair of lanes), so 0 <= start and start + 2 <= 2 JOINTS.
    let mask = unsafe { _mm_loadu_pd(PREFIX.as_ptr().add(start)) };
    Pair {
        x: _mm_and_pd(v.x, mask),
        y: _mm_and_pd(v.y, mask),
        z: _mm_and_pd(v.z, mask),
    }
}

/// Pair k of the elevation row: grad · (d_to - d_from), d_to the column at `p_to` for joints
/// below `moved_to` and zero for the others, d_from likewise; nalgebra's dot product,
/// (gx ex + gy ey) + gz ez.
#[inline]
#[target_feature(enable = "sse2")]
fn elevation_pair(lanes: &JointLanes, k: usize, ends: &Ends, grad: &Pair) -> __m128d {
    let to = below(&columns(lanes, k, &ends.p_to), ends.moved_to, k);
    let from = below(&columns(lanes, k, &ends.p_from), ends.moved_from, k);
    let (ex, ey, ez) = (
        _mm_sub_pd(to.x, from.x),
        _mm_sub_pd(to.y, from.y),
        _mm_sub_pd(to.z, from.z),
    );
    _mm_add_pd(
        _mm_add_pd(_mm_mul_pd(grad.x, ex), _mm_mul_pd(grad.y, ey)),
        _mm_mul_pd(grad.z, ez),
    )
}

struct Ends {
    p_from: Pair,
    p_to: Pair,
    moved_from: usize,
    moved_to: usize,
}

/// The elevation Jacobian's row (see [`crate::link_axis_elevation`]) on the lanes, for the
/// gradient `grad` of d_l and the link axis from `p_from` (moved by joints `0..moved_from`) to
/// `p_to` (`0..moved_to`), into `out`. Past both, grad · (0 - 0), as the general path has it.
///
/// Panics if `moved_from` or `moved_to` is more than the lanes' joints or `out`'s entries.
#[inline]
#[target_feature(enable = "sse2")]
pub(super) fn elevation_row(
    lanes: &JointLanes,
    (moved_from, p_from): (usize, &Vector3<f64>),
    (moved_to, p_to): (usize, &Vector3<f64>),
    grad: &Vector3<f64>,
    out: &mut [f64],
) {
    let moved = moved_from.max(moved_to);
    assert!(moved <= JointLanes::JOINTS && moved <= out.len());
    let ends = Ends {
        p_from: broadcast(p_from),
        p_to: broadcast(p_to),
        moved_from,
        moved_to,
    };
    let g = broadcast(grad);
    let (moving, still) = out.split_at_mut(moved);
    let (pairs, tail) = moving.as_chunks_mut::<2>();
    for (k, pair) in pairs.iter_mut().enumerate() {
        store(pair, elevation_pair(lanes, k, &ends, &g));
    }
    if let [last] = tail {
        *last = lo(elevation_pair(lanes, pairs.len(), &ends, &g));
    }
    // the general path's `d_to - d_from` of two zero columns, and its products by them
    let zero = Vector3::<f64>::zeros();
    #[allow(clippy::eq_op)]
    let past_both = grad.dot(&(zero - zero));
    still.fill(past_both);
}
