//! The URDF robot description as plain data: links (inertial, collision and visual geometry)
//! and joints (origin, axis, limits). `Chain` is built from it; `sim` reads the geometry and
//! inertias from it to build the physics arm.

use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

/// A whole URDF `<robot>`, links and joints in document order.
#[derive(Clone, Debug)]
pub struct Robot {
    pub name: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
}

#[derive(Clone, Debug)]
pub struct Link {
    pub name: String,
    pub inertial: Option<Inertial>,
    pub collisions: Vec<Geometry>,
    pub visuals: Vec<Geometry>,
}

/// `<inertial>`: mass and inertia tensor about the centre of mass, in the frame `origin`
/// (relative to the link frame).
#[derive(Clone, Debug)]
pub struct Inertial {
    pub origin: Isometry3<f64>,
    pub mass: f64,
    pub inertia: Matrix3<f64>,
}

/// One `<collision>` or `<visual>` element: a shape placed at `origin` in the link frame.
#[derive(Clone, Debug)]
pub struct Geometry {
    pub origin: Isometry3<f64>,
    pub shape: Shape,
}

/// URDF shapes. Cylinders and capsules have their axis along the local z axis (URDF convention).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    Box { size: Vector3<f64> },
    Cylinder { radius: f64, length: f64 },
    Sphere { radius: f64 },
    /// `<capsule radius length>`: not in the URDF spec, but common (length of the cylinder part).
    Capsule { radius: f64, length: f64 },
    Mesh { filename: String, scale: Vector3<f64> },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
}

#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    /// Pose of the joint frame (and of the child link at q = 0) in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Joint axis in the joint frame (default x, as URDF says).
    pub axis: Unit<Vector3<f64>>,
    pub limit: Option<Limit>,
}

/// `<limit>`. Position limits are absent (infinite) for continuous joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
}
