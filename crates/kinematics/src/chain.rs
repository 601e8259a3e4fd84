//! The constant model: one serial path of a URDF (or a DH table) from a base link to a tip
//! link, with fixed joints folded into the moving body before them.

use crate::dh::DhParam;
use crate::error::KinematicsError;
use crate::urdf::{JointKind, Limit, Robot, load_urdf, parse_urdf};
use nalgebra::{Isometry3, Unit, UnitQuaternion, Vector3};
use std::path::Path;

/// Index of a frame in [`Chain::frames`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FrameId(pub(crate) usize);

impl FrameId {
    /// The frame's index in [`KinematicsData`](crate::KinematicsData) and [`Chain::frames`].
    pub fn index(self) -> usize {
        self.0
    }
}

/// A link frame on the path.
#[derive(Clone, Debug)]
pub struct FrameInfo {
    /// The URDF link name.
    pub name: String,
    /// The number of moving joints between the base and this frame: joints `0..moved_by`
    /// move it, the others do not (their Jacobian columns are zero).
    pub moved_by: usize,
    /// Constant pose of the frame in the frame of the child link of joint `moved_by - 1`
    /// (the base for `moved_by == 0`); not the identity only after fixed joints.
    pub offset_local: Isometry3<f64>,
}

/// A moving joint of the chain.
#[derive(Clone, Debug)]
pub struct JointInfo {
    /// The URDF joint name.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// The link the joint moves.
    pub child_link: String,
    /// Position and velocity limits; `None` for a continuous joint without them.
    pub limit: Option<Limit>,
    /// Pose of the joint frame in the parent body's frame (fixed joints before it folded in).
    pub origin_local: Isometry3<f64>,
    /// Axis in the joint frame: rotation axis (revolute, continuous) or direction (prismatic).
    pub axis_local: Unit<Vector3<f64>>,
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum Motion {
    /// Rotation about the joint frame's z axis (the common case; cheaper).
    RevoluteZ,
    Revolute(Vector3<f64>),
    Prismatic(Vector3<f64>),
}

/// A serial kinematic chain: `dof()` moving joints, `frames()` every link on the path.
#[derive(Clone, Debug)]
pub struct Chain {
    pub(crate) joints: Vec<JointInfo>,
    pub(crate) motions: Vec<Motion>,
    pub(crate) frames: Vec<FrameInfo>,
    /// Whether `frames[f].offset_local` is the identity (then the frame is its body).
    pub(crate) frame_is_body: Vec<bool>,
    /// Whether joint j's origin translation is exactly (+0, +0, +0) (then rotating it gives
    /// +0 for any finite rotation, see [`crate::algorithms`]).
    pub(crate) origin_at_zero: Vec<bool>,
    /// Whether every joint is [`Motion::RevoluteZ`] (the fixed-size forward kinematics).
    pub(crate) all_revolute_z: bool,
    /// The frame of each joint's child link (its body, placed as the joint leaves it).
    pub(crate) joint_frames: Vec<usize>,
    /// The other frames moved by a joint, each with its body's frame (`joint_frames` of its
    /// `moved_by - 1`): placed after the chain, from the body's pose.
    pub(crate) frames_on_bodies: Vec<(usize, usize)>,
}

impl Chain {
    /// The path of `robot` from `base` down to `tip`. Errors if either link is unknown or
    /// `tip` does not hang below `base` (a tree gives no unique serial path then).
    pub fn from_robot(robot: &Robot, base: &str, tip: &str) -> Result<Chain, KinematicsError> {
        for link in [base, tip] {
            if robot.link(link).is_none() {
                return Err(KinematicsError::UnknownLink {
                    link: link.to_string(),
                });
            }
        }
        let no_path = |reason: String| KinematicsError::NoPath {
            base: base.to_string(),
            tip: tip.to_string(),
            reason,
        };
        // Walk up from the tip; the parser guarantees one parent joint per link.
        let mut path = Vec::new();
        let mut link = tip;
        while link != base {
            let Some(joint) = robot.joints.iter().find(|j| j.child == link) else {
                return Err(no_path(format!(
                    "`{tip}` does not hang below `{base}` (going up from `{tip}` reaches the \
                     root `{link}`)"
                )));
            };
            if path.len() == robot.joints.len() {
                return Err(no_path("the joints form a loop".to_string()));
            }
            path.push(joint);
            link = &joint.parent;
        }
        path.reverse();

        let mut builder = Builder::new(base);
        for joint in path {
            match joint.kind {
                JointKind::Fixed => builder.fixed(&joint.child, &joint.origin),
                kind => builder.moving(JointInfo {
                    name: joint.name.clone(),
                    kind,
                    child_link: joint.child.clone(),
                    limit: joint.limit,
                    origin_local: joint.origin,
                    axis_local: joint.axis,
                }),
            }
        }
        Ok(builder.finish())
    }

    /// The chain from `base` to `tip` of a URDF given as text.
    pub fn from_urdf_str(text: &str, base: &str, tip: &str) -> Result<Chain, KinematicsError> {
        Self::from_robot(&parse_urdf(text)?, base, tip)
    }

    /// As [`Chain::from_robot`]; URDF errors name the file.
    pub fn from_urdf_file(path: &Path, base: &str, tip: &str) -> Result<Chain, KinematicsError> {
        Self::from_robot(&load_urdf(path)?, base, tip)
    }

    /// A revolute chain from a standard DH table, in the URDF convention of `robots/lwr4.urdf`:
    /// frames `link_0` (the base, DH frame 0), `link_i` = DH frame i-1 · Rz(theta_offset_i + q_i)
    /// (i = 1..n) and `flange` = DH frame n; joints `joint_i` turn `link_i` about its z axis,
    /// so joint i's origin in `link_(i-1)` is Tz(d) Tx(a) Rx(alpha) of row i-1, then
    /// Rz(theta_offset) of row i. No limits.
    pub fn from_dh(params: &[DhParam]) -> Chain {
        let mut builder = Builder::new("link_0");
        let mut before = Isometry3::identity();
        for (i, p) in params.iter().enumerate() {
            let offset = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.theta_offset);
            builder.moving(JointInfo {
                name: format!("joint_{}", i + 1),
                kind: JointKind::Revolute,
                child_link: format!("link_{}", i + 1),
                limit: None,
                origin_local: before * offset,
                axis_local: Vector3::z_axis(),
            });
            before = p.after_joint();
        }
        builder.fixed("flange", &before);
        builder.finish()
    }

    /// Number of moving joints, the length of a configuration q.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Every link frame on the path, base first, tip last (fixed links included).
    pub fn frames(&self) -> &[FrameInfo] {
        &self.frames
    }

    /// The frame of link `name`, if it is on the chain.
    pub fn frame(&self, name: &str) -> Option<FrameId> {
        self.frames.iter().position(|f| f.name == name).map(FrameId)
    }

    /// Name and parent of a frame.
    pub fn frame_info(&self, frame: FrameId) -> &FrameInfo {
        &self.frames[frame.0]
    }

    /// The moving joints, in chain order (the order of q).
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    /// The last link of the chain (the default end-effector link).
    pub fn tip(&self) -> &FrameInfo {
        self.frames
            .last()
            .expect("a chain has its base frame at least")
    }

    /// The default elevation axis (§2.2): the last segment between the frames of two
    /// consecutive moving joints that has a non-zero length, as (from, to) = (the link that
    /// carries the joint, the link it moves). On the LWR4 this is the report's forearm,
    /// `link_5` -> `link_6` (DH frames 4 and 5, 0.39 m apart); `None` when every moving joint
    /// sits at the origin of the link before it.
    pub fn default_elevation_axis(&self) -> Option<(FrameId, FrameId)> {
        (0..self.joints.len()).rev().find_map(|j| {
            if self.joints[j].origin_local.translation.vector.norm() < 1e-9 {
                return None;
            }
            let to = self.frame(&self.joints[j].child_link)?;
            let from = match j {
                0 => FrameId(0),
                _ => self.frame(&self.joints[j - 1].child_link)?,
            };
            Some((from, to))
        })
    }

    /// `Ok` if `q` has one value per moving joint.
    pub fn check_configuration(&self, q: &[f64]) -> Result<(), KinematicsError> {
        if q.len() == self.dof() {
            Ok(())
        } else {
            Err(KinematicsError::ConfigurationLength {
                expected: self.dof(),
                found: q.len(),
            })
        }
    }
}

/// A link below the chain's base that is not on the chain (a gripper finger, a tool, a
/// sensor): held where its joint's [`crate::Joint::rest_position`] puts it.
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    /// The link.
    pub link: String,
    /// Its parent link (on the chain or another branch).
    pub parent: String,
    /// The joint between them.
    pub joint: String,
    /// That joint's type.
    pub kind: JointKind,
    /// The joint's held position (0 for a fixed joint).
    pub position: f64,
    /// Pose of `link` in `parent` at that position.
    pub parent_from_link: Isometry3<f64>,
}

/// Every link hanging below `chain`'s base off the chain, parents before children.
pub fn branches(robot: &Robot, chain: &Chain) -> Vec<Branch> {
    let on_chain = |l: &str| chain.frames.iter().any(|f| f.name == l);
    let mut out: Vec<Branch> = Vec::new();
    // Breadth-first from the chain's links: `parents` grows as branches are found.
    let mut parents: Vec<String> = chain.frames.iter().map(|f| f.name.clone()).collect();
    let mut i = 0;
    while i < parents.len() {
        let parent = parents[i].clone();
        for j in robot.joints.iter().filter(|j| j.parent == parent) {
            if on_chain(&j.child) || out.iter().any(|b| b.link == j.child) {
                continue;
            }
            let position = j.rest_position();
            out.push(Branch {
                link: j.child.clone(),
                parent: j.parent.clone(),
                joint: j.name.clone(),
                kind: j.kind,
                position,
                parent_from_link: j.transform(position),
            });
            parents.push(j.child.clone());
        }
        i += 1;
    }
    out
}

struct Builder {
    chain: Chain,
    /// Pose of the current link in the current body's frame.
    offset: Isometry3<f64>,
}

impl Builder {
    fn new(base: &str) -> Self {
        let mut b = Builder {
            chain: Chain {
                joints: Vec::new(),
                motions: Vec::new(),
                frames: Vec::new(),
                frame_is_body: Vec::new(),
                origin_at_zero: Vec::new(),
                all_revolute_z: true,
                joint_frames: Vec::new(),
                frames_on_bodies: Vec::new(),
            },
            offset: Isometry3::identity(),
        };
        b.push_frame(base);
        b
    }

    fn push_frame(&mut self, name: &str) {
        self.chain.frames.push(FrameInfo {
            name: name.to_string(),
            moved_by: self.chain.joints.len(),
            offset_local: self.offset,
        });
        self.chain
            .frame_is_body
            .push(self.offset == Isometry3::identity());
    }

    fn fixed(&mut self, child: &str, origin: &Isometry3<f64>) {
        self.offset *= origin;
        self.push_frame(child);
    }

    fn moving(&mut self, mut joint: JointInfo) {
        joint.origin_local = self.offset * joint.origin_local;
        let axis = joint.axis_local.into_inner();
        self.chain.motions.push(match joint.kind {
            JointKind::Prismatic => Motion::Prismatic(axis),
            _ if axis == Vector3::z() => Motion::RevoluteZ,
            _ => Motion::Revolute(axis),
        });
        let at_zero = joint
            .origin_local
            .translation
            .vector
            .iter()
            .all(|v| v.to_bits() == 0);
        self.chain.origin_at_zero.push(at_zero);
        let child = joint.child_link.clone();
        self.chain.joints.push(joint);
        self.offset = Isometry3::identity();
        self.chain.joint_frames.push(self.chain.frames.len());
        self.push_frame(&child);
    }

    fn finish(mut self) -> Chain {
        self.chain.all_revolute_z = self
            .chain
            .motions
            .iter()
            .all(|m| matches!(m, Motion::RevoluteZ));
        let chain = &mut self.chain;
        chain.frames_on_bodies = (0..chain.frames.len())
            .filter(|f| !chain.joint_frames.contains(f))
            .filter_map(|f| {
                let moved_by = chain.frames[f].moved_by;
                (moved_by > 0).then(|| (f, chain.joint_frames[moved_by - 1]))
            })
            .collect();
        self.chain
    }
}
