//! Forward kinematics and Jacobians, as free functions `f(chain, data, ..)`. Jacobians are
//! world-aligned and take joint columns in chain order; a joint that does not move the frame
//! gives a zero column.

use crate::chain::{Chain, FrameId, Motion};
use crate::data::{JointLanes, KinematicsData};
use nalgebra::{
    Isometry3, Matrix3xX, Matrix6xX, Point3, Quaternion, RowDVector, Translation3, UnitQuaternion,
    Vector3,
};

#[cfg(target_arch = "x86_64")]
mod jacobian_lanes;

/// Whether [`forward_kinematics`] takes the fixed-size path for `chain` (and so fills
/// `KinematicsData::lanes`, which the Jacobians then read on SSE2).
#[cfg(test)]
fn fixed_size(chain: &Chain) -> bool {
    chain.all_revolute_z && matches!(chain.dof(), 6 | 7)
}

/// World pose of every frame of `chain` at configuration `q`, and the world axis a_j and
/// origin o_j of every moving joint (kept in `data` for the Jacobians):
/// oMb_(j+1) = oMb_j · originMj · M_j(q_j), with M_j = Rot(axis, q_j) or Trans(q_j axis).
/// Rotations are unit quaternions; originMj's rotation times Rot(axis, q_j) is formed before
/// it meets the chain, so each joint puts one quaternion product on the dependency path.
///
/// Panics if `q.len() != chain.dof()`.
pub fn forward_kinematics(chain: &Chain, data: &mut KinematicsData, q: &[f64]) {
    assert_eq!(
        q.len(),
        chain.dof(),
        "q has the wrong length for this chain"
    );
    if chain.all_revolute_z {
        if let Ok(q) = <&[f64; 7]>::try_from(q) {
            return revolute_z_chain(chain, data, q);
        }
        if let Ok(q) = <&[f64; 6]>::try_from(q) {
            return revolute_z_chain(chain, data, q);
        }
    }
    any_chain(chain, data, q);
}

/// [`forward_kinematics`] for any chain: the reference the fixed-size path is tested against.
fn any_chain(chain: &Chain, data: &mut KinematicsData, q: &[f64]) {
    data.lanes_live = false;
    let frames = &chain.frames;
    let mut rot = UnitQuaternion::identity();
    let mut pos = Vector3::zeros();
    let mut f = 0;
    while f < frames.len() && frames[f].moved_by == 0 {
        data.frames_world[f] = place(chain, f, &rot, &pos);
        f += 1;
    }
    for (j, (joint, motion)) in chain.joints.iter().zip(&chain.motions).enumerate() {
        let origin = &joint.origin_local;
        let origin_rot = origin.rotation.quaternion();
        let joint_pos = pos + rot * origin.translation.vector;
        data.origins_world[j] = joint_pos;
        match *motion {
            Motion::RevoluteZ => {
                let (s, c) = (0.5 * q[j]).sin_cos();
                let (turned, axis) = turn_z(rot.quaternion(), origin_rot, s, c);
                rot = UnitQuaternion::new_unchecked(turned);
                pos = joint_pos;
                data.axes_world[j] = axis;
            }
            Motion::Revolute(axis) => {
                let (s, c) = (0.5 * q[j]).sin_cos();
                let m = origin_rot * Quaternion::from_parts(c, axis * s);
                rot = UnitQuaternion::new_unchecked(rot.quaternion() * m);
                pos = joint_pos;
                data.axes_world[j] = rot * axis;
            }
            Motion::Prismatic(axis) => {
                rot *= origin.rotation;
                let axis_world = rot * axis;
                data.axes_world[j] = axis_world;
                pos = joint_pos + axis_world * q[j];
            }
        }
        while f < frames.len() && frames[f].moved_by == j + 1 {
            data.frames_world[f] = place(chain, f, &rot, &pos);
            f += 1;
        }
    }
}

/// [`forward_kinematics`] for a chain of `N` joints that all turn about their frame's z axis
/// (the LWR4, the UR5, the Panda): the same operations in the same order as [`any_chain`], so
/// bit for bit the same poses, with three differences in how they are run. The seven
/// `sin_cos` come first (a call clobbers every vector register, so out of the chain's loop the
/// rotation and position stay in registers); the loops are over arrays of `N` (unrolled, no
/// bounds checks); and a joint origin at exactly (+0, +0, +0) is not rotated: `rot * 0` is
/// (+0, +0, +0) for a finite `rot` (every product in it is a signed zero and the last term
/// adds +0) and NaN for a NaN one, which is what `rot.w - rot.w` gives (`rot`'s components are
/// all finite or all NaN: a NaN half angle makes all four of `m` NaN), so
/// `pos + rot * 0 == pos + (rot.w - rot.w)` bit for bit, -0 + +0 = +0 included. The axes and
/// origins go to `data.lanes` (one coordinate to an array, for the Jacobians on SSE2) instead
/// of `axes_world` and `origins_world`. The loop stores only each joint's body pose (its child
/// link's frame, [`Chain::joint_frames`]); the frames after fixed joints are placed after it
/// from their bodies' stored poses, the same rotation and position read back (the loop's
/// search for a joint's frames, and the set-up of their `body · offset`, cost more than the
/// joint step's arithmetic).
fn revolute_z_chain<const N: usize>(chain: &Chain, data: &mut KinematicsData, q: &[f64; N]) {
    let half: [(f64, f64); N] = std::array::from_fn(|j| (0.5 * q[j]).sin_cos());
    let joints: &[_; N] = chain.joints.as_slice().try_into().expect("N joints");
    let at_zero: &[bool; N] = chain
        .origin_at_zero
        .as_slice()
        .try_into()
        .expect("N joints");
    assert!(N <= JointLanes::JOINTS);
    // without SSE2 the Jacobians take the general path, which reads `axes_world`
    data.lanes_live = cfg!(target_arch = "x86_64");
    let lanes = &mut data.lanes;
    let frames = chain.frames.as_slice();
    let world = &mut data.frames_world[..frames.len()];
    let is_body = &chain.frame_is_body[..frames.len()];
    let joint_frames: &[usize; N] = chain.joint_frames.as_slice().try_into().expect("N joints");
    let mut rot = UnitQuaternion::identity();
    let mut pos = Vector3::zeros();
    let mut f = 0;
    while f < frames.len() && frames[f].moved_by == 0 {
        world[f] = place_frame(is_body[f], &frames[f].offset_local, &rot, &pos);
        f += 1;
    }
    for j in 0..N {
        let origin = &joints[j].origin_local;
        let origin_rot = origin.rotation.quaternion();
        let joint_pos = if at_zero[j] {
            pos + Vector3::repeat(zero_or_nan(rot.w))
        } else {
            pos + rot * origin.translation.vector
        };
        let (s, c) = half[j];
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of every x86_64 target.
        let (turned, axis) = unsafe { lanes::turn_z(rot.quaternion(), origin_rot, s, c) };
        #[cfg(not(target_arch = "x86_64"))]
        let (turned, axis) = lanes::turn_z(rot.quaternion(), origin_rot, s, c);
        rot = UnitQuaternion::new_unchecked(turned);
        pos = joint_pos;
        lanes.set(j, &axis, &joint_pos);
        #[cfg(not(target_arch = "x86_64"))]
        {
            data.axes_world[j] = axis;
            data.origins_world[j] = joint_pos;
        }
        world[joint_frames[j]] = Isometry3::from_parts(Translation3::from(pos), rot);
    }
    // the frames after fixed joints, from their bodies' poses (the same rotation and position
    // as in the chain's loop, read back)
    for &(f, body) in &chain.frames_on_bodies {
        let (rot, pos) = (world[body].rotation, world[body].translation.vector);
        world[f] = place_frame(is_body[f], &frames[f].offset_local, &rot, &pos);
    }
}

/// One z-turning joint: the world rotation after it, `rot · (origin · (c, 0, 0, s))`, and
/// its world z axis, the new rotation's third column (the RevoluteZ arm of [`any_chain`], and
/// [`revolute_z_chain`]'s step where there are no SSE2 lanes).
#[inline]
fn turn_z(
    rot: &Quaternion<f64>,
    origin: &Quaternion<f64>,
    s: f64,
    c: f64,
) -> (Quaternion<f64>, Vector3<f64>) {
    let (w, x, y, z) = (origin.w, origin.i, origin.j, origin.k);
    let m = Quaternion::new(w * c - z * s, x * c + y * s, y * c - x * s, z * c + w * s);
    let r = rot * m;
    let (w, x, y, z) = (r.w, r.i, r.j, r.k);
    let axis = Vector3::new(
        2.0 * (x * z + w * y),
        2.0 * (y * z - w * x),
        1.0 - 2.0 * (x * x + y * y),
    );
    (r, axis)
}

#[cfg(not(target_arch = "x86_64"))]
mod lanes {
    pub(super) use super::turn_z;
}

/// The same joint step on pairs of lanes, (x, y) and (z, w) (nalgebra's order of a
/// quaternion's coordinates): every component is the same products summed in the same order as
/// in the scalar code, with `a - b` written `a + (-b)` (IEEE 754 defines the one as the other)
/// and `-(a b)` as `a (-b)` (a product's sign is its factors' signs, its magnitude rounds alike),
/// so the results are the same bits (a NaN's sign aside).
#[cfg(target_arch = "x86_64")]
mod lanes {
    use nalgebra::{Quaternion, Vector3};
    use std::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_cvtsd_f64, _mm_loadu_pd, _mm_mul_pd, _mm_set_pd, _mm_set1_pd,
        _mm_shuffle_pd, _mm_unpackhi_pd, _mm_unpacklo_pd, _mm_xor_pd,
    };

    /// The low lane.
    #[inline]
    #[target_feature(enable = "sse2")]
    pub(super) fn lo(v: __m128d) -> f64 {
        _mm_cvtsd_f64(v)
    }

    #[inline]
    #[target_feature(enable = "sse2")]
    fn hi(v: __m128d) -> f64 {
        _mm_cvtsd_f64(_mm_unpackhi_pd(v, v))
    }

    /// (b, a) from (a, b).
    #[inline]
    #[target_feature(enable = "sse2")]
    fn swap(v: __m128d) -> __m128d {
        _mm_shuffle_pd::<1>(v, v)
    }

    /// (a, -b) from (a, b).
    #[inline]
    #[target_feature(enable = "sse2")]
    fn neg_hi(v: __m128d) -> __m128d {
        _mm_xor_pd(v, _mm_set_pd(-0.0, 0.0))
    }

    /// (-a, b) from (a, b).
    #[inline]
    #[target_feature(enable = "sse2")]
    fn neg_lo(v: __m128d) -> __m128d {
        _mm_xor_pd(v, _mm_set_pd(0.0, -0.0))
    }

    #[inline]
    #[target_feature(enable = "sse2")]
    fn neg(v: __m128d) -> __m128d {
        _mm_xor_pd(v, _mm_set1_pd(-0.0))
    }

    #[inline]
    #[target_feature(enable = "sse2")]
    pub(super) fn turn_z(
        rot: &Quaternion<f64>,
        origin: &Quaternion<f64>,
        s: f64,
        c: f64,
    ) -> (Quaternion<f64>, Vector3<f64>) {
        let (cc, ss) = (_mm_set1_pd(c), _mm_set1_pd(s));
        // (x, y) and (z, w) straight from the coordinates' storage, (i, j, k, w)
        let o: &[f64; 4] = origin.coords.as_slice().try_into().expect("4 coordinates");
        // SAFETY: two f64 from o[0..2] and o[2..4].
        let (o_xy, o_zw) = unsafe { (_mm_loadu_pd(&o[0]), _mm_loadu_pd(&o[2])) };
        // m = origin · (c, 0, 0, s): (x c + y s, y c - x s), (z c + w s, w c - z s)
        let m_xy = _mm_add_pd(_mm_mul_pd(o_xy, cc), _mm_mul_pd(neg_hi(swap(o_xy)), ss));
        let m_zw = _mm_add_pd(_mm_mul_pd(o_zw, cc), _mm_mul_pd(neg_hi(swap(o_zw)), ss));
        // rot · m, nalgebra's product:
        // x = rw mx + rx mw + ry mz - rz my,  y = rw my - rx mz + ry mw + rz mx,
        // z = rw mz + rx my - ry mx + rz mw,  w = rw mw - rx mx - ry my - rz mz
        let (r_xy, r_zw) = (_mm_set_pd(rot.j, rot.i), _mm_set_pd(rot.w, rot.k));
        let rx = _mm_unpacklo_pd(r_xy, r_xy);
        let ry = _mm_unpackhi_pd(r_xy, r_xy);
        let rz = _mm_unpacklo_pd(r_zw, r_zw);
        let rw = _mm_unpackhi_pd(r_zw, r_zw);
        let mw_nmz = neg_hi(swap(m_zw));
        let nmy_mx = neg_lo(swap(m_xy));
        let my_nmx = neg_hi(swap(m_xy));
        let n_m_xy = neg(m_xy);
        let mut xy = _mm_add_pd(_mm_mul_pd(rw, m_xy), _mm_mul_pd(rx, mw_nmz));
        xy = _mm_add_pd(xy, _mm_mul_pd(ry, m_zw));
        xy = _mm_add_pd(xy, _mm_mul_pd(rz, nmy_mx));
        let mut zw = _mm_add_pd(_mm_mul_pd(rw, m_zw), _mm_mul_pd(rx, my_nmx));
        zw = _mm_add_pd(zw, _mm_mul_pd(ry, n_m_xy));
        zw = _mm_add_pd(zw, _mm_mul_pd(rz, mw_nmz));
        // the z column: (2 (x z + w y), 2 (y z - w x)), 1 - 2 (x x + y y)
        let z = _mm_unpacklo_pd(zw, zw);
        let w_nw = neg_hi(_mm_unpackhi_pd(zw, zw));
        let sum = _mm_add_pd(_mm_mul_pd(xy, z), _mm_mul_pd(w_nw, swap(xy)));
        let a_xy = _mm_mul_pd(_mm_set1_pd(2.0), sum);
        let sq = _mm_mul_pd(xy, xy);
        let a_z = 1.0 - 2.0 * (lo(sq) + hi(sq));
        (
            Quaternion::new(hi(zw), lo(xy), hi(xy), lo(zw)),
            Vector3::new(lo(a_xy), hi(a_xy), a_z),
        )
    }
}

/// `x - x`: +0 for a finite `x`, NaN for a NaN or infinite one.
#[inline]
#[allow(clippy::eq_op)]
fn zero_or_nan(x: f64) -> f64 {
    x - x
}

#[inline]
fn place_frame(
    is_body: bool,
    offset: &Isometry3<f64>,
    rot: &UnitQuaternion<f64>,
    pos: &Vector3<f64>,
) -> Isometry3<f64> {
    let body = Isometry3::from_parts(Translation3::from(*pos), *rot);
    if is_body { body } else { body * offset }
}

#[inline]
fn place(chain: &Chain, f: usize, rot: &UnitQuaternion<f64>, pos: &Vector3<f64>) -> Isometry3<f64> {
    place_frame(
        chain.frame_is_body[f],
        &chain.frames[f].offset_local,
        rot,
        pos,
    )
}

/// World position of the point `p_local` given in `frame`: oMf · p_local.
pub fn point_world(
    chain: &Chain,
    data: &KinematicsData,
    frame: FrameId,
    p_local: &Vector3<f64>,
) -> Point3<f64> {
    point_world_at(chain, data, frame, p_local)
}

/// [`point_world`]'s body, inlined into it and into [`point_jacobian`].
#[inline(always)]
fn point_world_at(
    _chain: &Chain,
    data: &KinematicsData,
    frame: FrameId,
    p_local: &Vector3<f64>,
) -> Point3<f64> {
    let pose = &data.frames_world[frame.0];
    if p_local.iter().all(|v| v.to_bits() == 0) {
        // The frame's origin: oMf · p = R p + t, and R (+0, +0, +0) is (+0, +0, +0) for a
        // finite R and NaN for a NaN one (see `revolute_z_chain`), as is `w - w`.
        Point3::from(Vector3::repeat(zero_or_nan(pose.rotation.w)) + pose.translation.vector)
    } else {
        pose * Point3::from(*p_local)
    }
}

/// 3 x n position Jacobian of the point `p_local` fixed in `frame`, world-aligned:
/// column j = a_j × (p - o_j) (revolute) or a_j (prismatic) for the joints that move the
/// frame, zero for the others. Needs [`forward_kinematics`] first.
///
/// Panics if `out.ncols() != chain.dof()`.
pub fn point_jacobian(
    chain: &Chain,
    data: &KinematicsData,
    frame: FrameId,
    p_local: &Vector3<f64>,
    out: &mut Matrix3xX<f64>,
) {
    let p = point_world_at(chain, data, frame, p_local);
    point_jacobian_at(chain, data, frame, &p, out);
}

/// As [`point_jacobian`], for the point `p_world` given in world coordinates and moving with
/// `frame` (e.g. a closest point on a link found by a distance query).
pub fn point_jacobian_world(
    chain: &Chain,
    data: &KinematicsData,
    frame: FrameId,
    p_world: &Point3<f64>,
    out: &mut Matrix3xX<f64>,
) {
    point_jacobian_at(chain, data, frame, p_world, out);
}

/// [`point_jacobian_world`]'s body, inlined into it and into [`point_jacobian`] (one call each).
#[inline(always)]
fn point_jacobian_at(
    chain: &Chain,
    data: &KinematicsData,
    frame: FrameId,
    p_world: &Point3<f64>,
    out: &mut Matrix3xX<f64>,
) {
    assert_eq!(
        out.ncols(),
        chain.dof(),
        "Jacobian has the wrong number of columns"
    );
    let moved_by = chain.frames[frame.0].moved_by;
    #[cfg(target_arch = "x86_64")]
    {
        if data.lanes_live {
            // SAFETY: SSE2 is part of every x86_64 target.
            unsafe {
                jacobian_lanes::point_columns(
                    &data.lanes,
                    moved_by,
                    &p_world.coords,
                    out.as_mut_slice(),
                );
            }
            return;
        }
    }
    point_columns_any(chain, data, moved_by, p_world, out);
}

/// The point Jacobian's columns for any chain: the reference the lanes are tested against.
fn point_columns_any(
    chain: &Chain,
    data: &KinematicsData,
    moved_by: usize,
    p_world: &Point3<f64>,
    out: &mut Matrix3xX<f64>,
) {
    let (moving, still) = out.as_mut_slice().split_at_mut(3 * moved_by);
    let joints = joints_world(chain, data);
    for (column, ((motion, axis), origin)) in moving.chunks_exact_mut(3).zip(joints) {
        let c = linear_column(motion, axis, origin, &p_world.coords);
        column.copy_from_slice(c.as_slice());
    }
    for column in still.chunks_exact_mut(3) {
        column.copy_from_slice(&[0.0; 3]);
    }
}

/// Each joint's motion with its world axis and origin ([`forward_kinematics`]'s), in chain
/// order.
fn joints_world<'a>(
    chain: &'a Chain,
    data: &'a KinematicsData,
) -> impl Iterator<Item = ((&'a Motion, &'a Vector3<f64>), &'a Vector3<f64>)> {
    chain
        .motions
        .iter()
        .zip(&data.axes_world)
        .zip(&data.origins_world)
}

#[inline]
fn linear_column(
    motion: &Motion,
    axis: &Vector3<f64>,
    origin: &Vector3<f64>,
    p: &Vector3<f64>,
) -> Vector3<f64> {
    match motion {
        Motion::Prismatic(_) => *axis,
        _ => axis.cross(&(p - origin)),
    }
}

/// 6 x n geometric Jacobian of `frame` at its origin, world-aligned, rows [linear; angular]:
/// column j = [a_j × (p - o_j); a_j] (revolute) or [a_j; 0] (prismatic), zero for joints
/// that do not move the frame.
///
/// Panics if `out.ncols() != chain.dof()`.
pub fn frame_jacobian(
    chain: &Chain,
    data: &KinematicsData,
    frame: FrameId,
    out: &mut Matrix6xX<f64>,
) {
    assert_eq!(
        out.ncols(),
        chain.dof(),
        "Jacobian has the wrong number of columns"
    );
    let p = data.frames_world[frame.0].translation.vector;
    let moved_by = chain.frames[frame.0].moved_by;
    #[cfg(target_arch = "x86_64")]
    {
        if data.lanes_live {
            // SAFETY: SSE2 is part of every x86_64 target.
            unsafe { jacobian_lanes::frame_columns(&data.lanes, moved_by, &p, out.as_mut_slice()) };
            return;
        }
    }
    frame_columns_any(chain, data, moved_by, &p, out);
}

/// The frame Jacobian's columns for any chain: the reference the lanes are tested against.
fn frame_columns_any(
    chain: &Chain,
    data: &KinematicsData,
    moved_by: usize,
    p: &Vector3<f64>,
    out: &mut Matrix6xX<f64>,
) {
    let (moving, still) = out.as_mut_slice().split_at_mut(6 * moved_by);
    let joints = joints_world(chain, data);
    for (column, ((motion, axis), origin)) in moving.chunks_exact_mut(6).zip(joints) {
        let angular = match motion {
            Motion::Prismatic(_) => Vector3::zeros(),
            _ => *axis,
        };
        let linear = linear_column(motion, axis, origin, p);
        column[..3].copy_from_slice(linear.as_slice());
        column[3..].copy_from_slice(angular.as_slice());
    }
    for column in still.chunks_exact_mut(6) {
        column.copy_from_slice(&[0.0; 6]);
    }
}

/// Below this sin(phi) the factor of eq. (7) is clamped (see [`Elevation::phi_jacobian_factor`]).
pub const SIN_PHI_MIN: f64 = 1e-6;

/// The elevation of a link axis p_l = p_to - p_from (§2.2): phi = acos(p_l,z / ||p_l||).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elevation {
    /// phi = acos(p_l,z / ||p_l||) (rad).
    pub phi: f64,
    /// d_l = cos(phi) = p_l,z / ||p_l||.
    pub cos_phi: f64,
    /// p_l = p_to - p_from in world coordinates (not normalised).
    pub axis_world: Vector3<f64>,
}

impl Elevation {
    /// sin(phi) = ||(p_l,x, p_l,y)|| / ||p_l||, accurate also near phi = 0.
    pub fn sin_phi(&self) -> f64 {
        let n = self.axis_world.norm();
        if n == 0.0 {
            0.0
        } else {
            self.axis_world.xy().norm() / n
        }
    }

    /// d phi / d d_l = -1 / sqrt(1 - d_l^2) = -1 / sin(phi), the factor eq. (8) drops from
    /// eq. (7): d phi/dq = factor · (eq. (8)). At phi = 0 the true factor is infinite while
    /// eq. (8) vanishes (like sin(phi)); their product stays bounded but flips direction
    /// across the vertical. Clamped: sin(phi) is taken as at least [`SIN_PHI_MIN`], so the
    /// product is finite everywhere, exact for sin(phi) >= SIN_PHI_MIN, and goes to zero at
    /// phi = 0.
    pub fn phi_jacobian_factor(&self) -> f64 {
        -1.0 / self.sin_phi().max(SIN_PHI_MIN)
    }
}

/// Elevation of the axis from the origin of `from` to the origin of `to`, and in `jac_cos_out`
/// the 1 x n Jacobian of d_l = cos(phi), eq. (8):
/// J = (ẑ^T ||p_l||^2 - p_l,z p_l^T) / ||p_l||^3 · (J_to - J_from).
/// Multiply by [`Elevation::phi_jacobian_factor`] for the Jacobian of phi itself, eq. (7).
/// If the two origins coincide, phi = 0 and the Jacobian is zero.
///
/// Panics if `jac_cos_out.len() != chain.dof()`.
pub fn link_axis_elevation(
    chain: &Chain,
    data: &KinematicsData,
    from: FrameId,
    to: FrameId,
    jac_cos_out: &mut RowDVector<f64>,
) -> Elevation {
    assert_eq!(
        jac_cos_out.len(),
        chain.dof(),
        "Jacobian has the wrong number of columns"
    );
    let p_from = data.frames_world[from.0].translation.vector;
    let p_to = data.frames_world[to.0].translation.vector;
    let p = p_to - p_from;
    let norm2 = p.norm_squared();
    if norm2 == 0.0 {
        jac_cos_out.fill(0.0);
        return Elevation {
            phi: 0.0,
            cos_phi: 1.0,
            axis_world: p,
        };
    }
    let norm = norm2.sqrt();
    // gradient of d_l with respect to p_l
    let grad = (Vector3::z() * norm2 - p * p.z) / (norm2 * norm);
    let from = (chain.frames[from.0].moved_by, &p_from);
    let to = (chain.frames[to.0].moved_by, &p_to);
    elevation_row(chain, data, from, to, &grad, jac_cos_out.as_mut_slice());
    Elevation {
        phi: p.xy().norm().atan2(p.z),
        cos_phi: p.z / norm,
        axis_world: p,
    }
}

/// One end of a link axis: the joints `0..moved_by` that move it, and its world position.
type End<'a> = (usize, &'a Vector3<f64>);

/// The row of [`link_axis_elevation`]: grad · (J_to - J_from) for the axis from `p_from`, moved
/// by joints `0..moved_from`, to `p_to`, moved by `0..moved_to`.
fn elevation_row(
    chain: &Chain,
    data: &KinematicsData,
    from: End,
    to: End,
    grad: &Vector3<f64>,
    out: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if data.lanes_live {
            // SAFETY: SSE2 is part of every x86_64 target.
            unsafe { jacobian_lanes::elevation_row(&data.lanes, from, to, grad, out) };
            return;
        }
    }
    elevation_row_any(chain, data, from, to, grad, out);
}

/// [`elevation_row`] for any chain: the reference the lanes are tested against.
fn elevation_row_any(
    chain: &Chain,
    data: &KinematicsData,
    (moved_from, p_from): End,
    (moved_to, p_to): End,
    grad: &Vector3<f64>,
    out: &mut [f64],
) {
    let joints = joints_world(chain, data);
    for (j, (out_j, ((motion, axis), o))) in out.iter_mut().zip(joints).enumerate() {
        let d_to = if j < moved_to {
            linear_column(motion, axis, o, p_to)
        } else {
            Vector3::zeros()
        };
        let d_from = if j < moved_from {
            linear_column(motion, axis, o, p_from)
        } else {
            Vector3::zeros()
        };
        *out_j = grad.dot(&(d_to - d_from));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DhParam;
    use std::path::Path;

    fn urdf_chain(path: &str, base: &str, tip: &str) -> Chain {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        Chain::from_urdf_file(&root.join(path), base, tip).unwrap()
    }

    /// Random configurations over several turns, and the values where signed zeros and NaN
    /// could tell two orders of the same operations apart.
    fn configurations(n: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut u = fixtures::uniform(seed);
        let mut qs: Vec<Vec<f64>> = (0..500)
            .map(|_| (0..n).map(|_| 20.0 * u() - 10.0).collect())
            .collect();
        let special = [
            0.0,
            -0.0,
            std::f64::consts::PI,
            -std::f64::consts::PI,
            1e-300,
        ];
        for (k, &v) in special.iter().enumerate() {
            qs.push(vec![v; n]);
            qs.push(
                (0..n)
                    .map(|j| if j % 2 == k % 2 { v } else { u() })
                    .collect(),
            );
        }
        for bad in [f64::NAN, f64::INFINITY] {
            for j in 0..n {
                let mut q: Vec<f64> = (0..n).map(|_| u()).collect();
                q[j] = bad;
                qs.push(q);
            }
        }
        qs
    }

    /// A value's bits, every NaN alike (the SSE2 joint step may flip a NaN's sign).
    fn bits_of(v: &f64) -> u64 {
        if v.is_nan() { u64::MAX } else { v.to_bits() }
    }

    /// Every pose, and every axis and origin through the accessors (from the lanes or the
    /// general path's arrays).
    fn bits(data: &KinematicsData) -> Vec<u64> {
        let mut out = Vec::new();
        for pose in &data.frames_world {
            out.extend(pose.translation.vector.iter().map(bits_of));
            out.extend(pose.rotation.coords.iter().map(bits_of));
        }
        for j in 0..data.axes_world.len() {
            out.extend(data.joint_axis_world(j).iter().map(bits_of));
            out.extend(data.joint_origin_world(j).iter().map(bits_of));
        }
        out
    }

    /// The chains of the fixed-size path: the LWR4 to its flange (a fixed frame after the
    /// last joint) and to link_7, the Panda, and DH chains of 7 and 6 joints.
    fn fixed_size_chains() -> [Chain; 5] {
        let mut dh6 = DhParam::lwr4()[..6].to_vec();
        dh6[2].theta_offset = 0.3;
        let chains = [
            urdf_chain("robots/lwr4.urdf", "link_0", "flange"),
            urdf_chain("robots/lwr4.urdf", "link_0", "link_7"),
            urdf_chain(
                "robots/panda_description/urdf/panda.urdf",
                "panda_link0",
                "panda_hand_tcp",
            ),
            Chain::from_dh(&DhParam::lwr4()),
            Chain::from_dh(&dh6),
        ];
        for (c, chain) in chains.iter().enumerate() {
            assert!(fixed_size(chain), "chain {c} takes the fixed-size path");
        }
        chains
    }

    /// Lanes past the chain's joints, which the pairs of lanes read: they must stay zero.
    fn padding_bits(data: &KinematicsData) -> Vec<u64> {
        let n = data.axes_world.len();
        let lanes = &data.lanes;
        let rows = lanes.axis.iter().chain(&lanes.origin);
        rows.flat_map(|row| row[n..].iter().map(bits_of)).collect()
    }

    /// The fixed-size path's data (`fast`, with its axes and origins in the lanes) and the
    /// general path's (`general`, in `axes_world` and `origins_world`) at `q`.
    fn both_paths(
        chain: &Chain,
        fast: &mut KinematicsData,
        general: &mut KinematicsData,
        q: &[f64],
    ) {
        forward_kinematics(chain, fast, q);
        any_chain(chain, general, q);
        assert!(fast.lanes_live && !general.lanes_live);
    }

    #[test]
    fn fixed_size_forward_kinematics_is_bit_for_bit_the_general_one() {
        for (c, chain) in fixed_size_chains().iter().enumerate() {
            let (mut fast, mut general) = (KinematicsData::new(chain), KinematicsData::new(chain));
            let zeros = vec![0; 6 * (JointLanes::JOINTS - chain.dof())];
            assert_eq!(padding_bits(&fast), zeros, "chain {c}, new");
            for q in configurations(chain.dof(), 17 + c as u64) {
                both_paths(chain, &mut fast, &mut general, &q);
                assert_eq!(bits(&fast), bits(&general), "chain {c} at q = {q:?}");
                assert_eq!(padding_bits(&fast), zeros, "chain {c} at q = {q:?}");
                for f in 0..chain.frames.len() {
                    let pose = &general.frames_world[f];
                    let origin = pose * Point3::origin();
                    let p = point_world(chain, &fast, FrameId(f), &Vector3::zeros());
                    let (a, b) = (
                        p.coords.map(|v| bits_of(&v)),
                        origin.coords.map(|v| bits_of(&v)),
                    );
                    assert_eq!(a, b, "origin of frame {f} of chain {c} at q = {q:?}");
                }
            }
        }
    }

    /// Points where the signed zeros, NaN and infinities of a column's products show: the
    /// frame's origin, zeros of either sign, a point on a joint's axis, random ones.
    fn special_points(u: &mut impl FnMut() -> f64) -> Vec<Vector3<f64>> {
        let mut points = vec![
            Vector3::zeros(),
            Vector3::repeat(-0.0),
            Vector3::new(0.0, -0.0, 0.2),
            Vector3::new(-0.0, 0.0, 0.0),
            Vector3::new(f64::NAN, 0.0, 0.1),
            Vector3::new(0.0, f64::INFINITY, 0.0),
            Vector3::new(0.1, 0.0, f64::NEG_INFINITY),
        ];
        points.extend((0..4).map(|_| Vector3::new(u() - 0.5, u() - 0.5, u() - 0.5)));
        points
    }

    fn matrix_bits<const R: usize>(
        m: &nalgebra::OMatrix<f64, nalgebra::Const<R>, nalgebra::Dyn>,
    ) -> Vec<u64> {
        m.iter().map(bits_of).collect()
    }

    /// A sample of [`configurations`]: every fifth, and all the special ones at its end.
    fn some_configurations(n: usize, seed: u64) -> Vec<Vec<f64>> {
        let all = configurations(n, seed);
        let special = all.iter().rev().take(40).cloned();
        all.iter().step_by(5).cloned().chain(special).collect()
    }

    #[test]
    fn fixed_size_point_and_frame_jacobians_are_bit_for_bit_the_general_ones() {
        for (c, chain) in fixed_size_chains().iter().enumerate() {
            let n = chain.dof();
            let (mut fast, mut general) = (KinematicsData::new(chain), KinematicsData::new(chain));
            let mut jac = [Matrix3xX::repeat(n, 7.0), Matrix3xX::repeat(n, 7.0)];
            let mut jac6 = [Matrix6xX::repeat(n, 7.0), Matrix6xX::repeat(n, 7.0)];
            let mut u = fixtures::uniform(31 + c as u64);
            for q in some_configurations(n, 23 + c as u64) {
                both_paths(chain, &mut fast, &mut general, &q);
                let points = special_points(&mut u);
                for f in 0..chain.frames.len() {
                    let frame = FrameId(f);
                    let mut check = |p_world: &Point3<f64>, what: &str| {
                        point_jacobian_world(chain, &fast, frame, p_world, &mut jac[0]);
                        point_jacobian_world(chain, &general, frame, p_world, &mut jac[1]);
                        let (a, b) = (matrix_bits(&jac[0]), matrix_bits(&jac[1]));
                        assert_eq!(a, b, "chain {c} frame {f} {what} {p_world:?} at q = {q:?}");
                    };
                    for p_local in &points {
                        check(&point_world(chain, &general, frame, p_local), "local");
                        check(&Point3::from(*p_local), "world");
                    }
                    // on a joint's axis, through its origin: d = p - o has exact zeros
                    for j in 0..n {
                        let (o, a) = (general.origins_world[j], general.axes_world[j]);
                        check(&Point3::from(o), "origin");
                        check(&Point3::from(o + a * 0.5), "axis");
                    }
                    for p_local in &points {
                        point_jacobian(chain, &fast, frame, p_local, &mut jac[0]);
                        point_jacobian(chain, &general, frame, p_local, &mut jac[1]);
                        let (a, b) = (matrix_bits(&jac[0]), matrix_bits(&jac[1]));
                        assert_eq!(a, b, "chain {c} frame {f} local {p_local:?} at q = {q:?}");
                    }
                    frame_jacobian(chain, &fast, frame, &mut jac6[0]);
                    frame_jacobian(chain, &general, frame, &mut jac6[1]);
                    let (a, b) = (matrix_bits(&jac6[0]), matrix_bits(&jac6[1]));
                    assert_eq!(a, b, "chain {c} frame {f} at q = {q:?}");
                }
            }
        }
    }

    /// Gradients with signed zeros, NaN and infinities, and the ones of actual link axes.
    fn special_gradients(u: &mut impl FnMut() -> f64) -> Vec<Vector3<f64>> {
        vec![
            Vector3::zeros(),
            Vector3::repeat(-0.0),
            Vector3::new(-0.0, 0.0, 1.0),
            Vector3::new(0.3, -0.0, f64::NAN),
            Vector3::new(f64::INFINITY, 0.5, -0.0),
            Vector3::new(u() - 0.5, u() - 0.5, u() - 0.5),
        ]
    }

    #[test]
    fn fixed_size_elevation_rows_are_bit_for_bit_the_general_ones() {
        for (c, chain) in fixed_size_chains().iter().enumerate() {
            let n = chain.dof();
            let (mut fast, mut general) = (KinematicsData::new(chain), KinematicsData::new(chain));
            let mut u = fixtures::uniform(47 + c as u64);
            let mut rows = [vec![7.0; n], vec![7.0; n]];
            let mut jac = [RowDVector::repeat(n, 7.0), RowDVector::repeat(n, 7.0)];
            for q in some_configurations(n, 29 + c as u64) {
                both_paths(chain, &mut fast, &mut general, &q);
                let gradients = special_gradients(&mut u);
                let frames = chain.frames.len();
                for (from, to) in (0..frames).flat_map(|a| (0..frames).map(move |b| (a, b))) {
                    let position = |f: usize| general.frames_world[f].translation.vector;
                    let (p_from, p_to) = (position(from), position(to));
                    let from_end = (chain.frames[from].moved_by, &p_from);
                    let to_end = (chain.frames[to].moved_by, &p_to);
                    for grad in &gradients {
                        elevation_row(chain, &fast, from_end, to_end, grad, &mut rows[0]);
                        elevation_row(chain, &general, from_end, to_end, grad, &mut rows[1]);
                        let [a, b] = rows
                            .each_ref()
                            .map(|r| r.iter().map(bits_of).collect::<Vec<_>>());
                        assert_eq!(a, b, "chain {c} {from} -> {to} grad {grad:?} q = {q:?}");
                    }
                    let (from, to) = (FrameId(from), FrameId(to));
                    let e_fast = link_axis_elevation(chain, &fast, from, to, &mut jac[0]);
                    let e_general = link_axis_elevation(chain, &general, from, to, &mut jac[1]);
                    let [a, b] = jac
                        .each_ref()
                        .map(|r| r.iter().map(bits_of).collect::<Vec<_>>());
                    assert_eq!(a, b, "chain {c} {from:?} -> {to:?} q = {q:?}");
                    let e_bits = |e: &Elevation| [e.phi, e.cos_phi].map(|v| bits_of(&v));
                    assert_eq!(e_bits(&e_fast), e_bits(&e_general));
                }
            }
        }
    }
}
