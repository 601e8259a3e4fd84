//! kinematics: a URDF robot model, a serial chain built from it (or from a DH table), forward
//! kinematics, point, frame and link-axis-elevation Jacobians, with a reusable workspace.

pub mod urdf;

pub use urdf::{
    Geometry, Inertial, Joint, JointKind, Limit, Link, Robot, Shape, UrdfError, load_urdf,
    parse_urdf,
};
