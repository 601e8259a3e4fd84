//! The mutable workspace of the kinematics algorithms, sized once for a chain.

use crate::chain::{Chain, FrameId};
use nalgebra::{Isometry3, Vector3};

/// World poses of every frame, and world axes and origins of every moving joint, as left by
/// the last [`crate::forward_kinematics`] (identity / z / zero before the first).
#[derive(Clone, Debug)]
pub struct KinematicsData {
    pub(crate) frames_world: Vec<Isometry3<f64>>,
    /// The joints' axes and origins as the general path of forward kinematics leaves them.
    pub(crate) axes_world: Vec<Vector3<f64>>,
    pub(crate) origins_world: Vec<Vector3<f64>>,
    /// The same one coordinate to an array, as the fixed-size path leaves them (it writes
    /// these only; see [`crate::algorithms`]).
    pub(crate) lanes: JointLanes,
    /// Whether the last forward kinematics took the fixed-size path: the axes and origins are
    /// in `lanes`, not in `axes_world` and `origins_world`.
    pub(crate) lanes_live: bool,
}

/// The joints of a chain of at most [`JointLanes::JOINTS`], one coordinate to an array:
/// `axis[c][j]` is coordinate c of joint j's world axis, `origin[c][j]` of its origin (the SSE2
/// Jacobians read joints 2k and 2k + 1 as one pair of lanes). Entries past the chain's joints
/// are zero.
#[derive(Clone, Debug)]
#[repr(C, align(16))]
pub(crate) struct JointLanes {
    pub(crate) axis: [[f64; JointLanes::JOINTS]; 3],
    pub(crate) origin: [[f64; JointLanes::JOINTS]; 3],
}

impl JointLanes {
    pub(crate) const JOINTS: usize = 8;

    /// The state before any forward kinematics, as `KinematicsData::new` leaves the axes
    /// (z) and origins (zero) of the first `dof` joints.
    fn new(dof: usize) -> Self {
        let mut lanes = Self {
            axis: [[0.0; Self::JOINTS]; 3],
            origin: [[0.0; Self::JOINTS]; 3],
        };
        lanes.axis[2][..dof.min(Self::JOINTS)].fill(1.0);
        lanes
    }

    /// Joint j's world axis.
    pub(crate) fn axis(&self, j: usize) -> Vector3<f64> {
        Vector3::new(self.axis[0][j], self.axis[1][j], self.axis[2][j])
    }

    /// Joint j's world origin.
    pub(crate) fn origin(&self, j: usize) -> Vector3<f64> {
        Vector3::new(self.origin[0][j], self.origin[1][j], self.origin[2][j])
    }

    /// Joint j's world axis and origin.
    #[inline]
    pub(crate) fn set(&mut self, j: usize, axis: &Vector3<f64>, origin: &Vector3<f64>) {
        for c in 0..3 {
            self.axis[c][j] = axis[c];
            self.origin[c][j] = origin[c];
        }
    }
}

impl KinematicsData {
    /// A workspace sized for `chain` (all poses identity until forward kinematics).
    pub fn new(chain: &Chain) -> Self {
        Self {
            frames_world: vec![Isometry3::identity(); chain.frames().len()],
            axes_world: vec![Vector3::z(); chain.dof()],
            origins_world: vec![Vector3::zeros(); chain.dof()],
            lanes: JointLanes::new(chain.dof()),
            lanes_live: false,
        }
    }

    /// World pose of frame `f` (oMf): maps coordinates in the frame to world coordinates.
    pub fn frame_pose(&self, f: FrameId) -> &Isometry3<f64> {
        &self.frames_world[f.0]
    }

    /// Unit axis of moving joint `j` in world coordinates.
    ///
    /// Panics if `j` is not a joint of the chain.
    pub fn joint_axis_world(&self, j: usize) -> Vector3<f64> {
        let axis = self.axes_world[j];
        if self.lanes_live {
            self.lanes.axis(j)
        } else {
            axis
        }
    }

    /// Origin of the frame of moving joint `j` in world coordinates (a point on its axis).
    ///
    /// Panics if `j` is not a joint of the chain.
    pub fn joint_origin_world(&self, j: usize) -> Vector3<f64> {
        let origin = self.origins_world[j];
        if self.lanes_live {
            self.lanes.origin(j)
        } else {
            origin
        }
    }
}
