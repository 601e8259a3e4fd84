//! Errors of the simulation crate.

/// What can go wrong building the simulated world.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The URDF does not make a Rapier multibody.
    #[error("cannot build the physics arm: {reason}")]
    ArmModel {
        /// Why.
        reason: String,
    },
    /// A joint state of the wrong length.
    #[error("joint state has {got} values, the chain has {expected} joints")]
    JointCount {
        /// Joints of the chain.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A joint position outside its limits or not finite.
    #[error("joint `{joint}` = {value} is outside its limits [{lower}, {upper}] or not finite")]
    JointOutOfLimits {
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A link the joints move has no mass (the physics arm cannot move it).
    #[error("moving link `{link}` has no positive mass (an <inertial> with mass > 0 is needed)")]
    LinkMass {
        /// The link.
        link: String,
    },
    /// A link the physics arm simulates has an inertia no body has.
    #[error(
        "link `{link}` has an inertia with a negative principal moment ({moment:e} kg m^2): the physics arm cannot simulate it (a body's principal moments are >= 0)"
    )]
    LinkInertia {
        /// The link.
        link: String,
        /// Its most negative principal moment.
        moment: f64,
    },
    /// A command-line value (`--duration`) that cannot be run.
    #[error("{message}")]
    Argument {
        /// What is wrong, naming the argument.
        message: String,
    },
    /// An obstacle with a bad size or pose.
    #[error("obstacle `{name}`: {reason}")]
    InvalidObstacle {
        /// The obstacle.
        name: String,
        /// Why.
        reason: String,
    },
    /// Physics settings out of range.
    #[error("physics settings: {reason}")]
    InvalidPhysicsConfig {
        /// Why.
        reason: String,
    },
    /// A scene file error, located.
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    /// The robot file could not be read.
    #[error("{path}: {source}")]
    Robot {
        /// The robot file.
        path: std::path::PathBuf,
        /// Why.
        source: kinematics::UrdfError,
    },
    /// A mesh file of the URDF (the error names the URDF, the line and the paths tried).
    #[error(transparent)]
    Mesh(kinematics::UrdfError),
    /// The scene's chain could not be built.
    #[error("{path}: {source}")]
    Chain {
        /// The robot file.
        path: std::path::PathBuf,
        /// Why.
        source: kinematics::KinematicsError,
    },
    /// The controller refused its configuration or a state.
    #[error("controller: {0}")]
    Control(#[from] control::ControlError),
    /// The tick sink (the MCAP log, say) failed.
    #[error(transparent)]
    Sink(control::SinkError),
    /// A file or directory could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A state or command of a tick became NaN or infinite.
    #[error("at t = {t:.4} s the {what} is not finite: the simulation diverged")]
    Diverged {
        /// Simulation time (s).
        t: f64,
        /// Which value, e.g. `joint position q[3]`.
        what: String,
    },
    /// A figure of the run's summary overflowed (a target 1e300 m away).
    #[error("the run diverged: its {what} is not finite ({value})")]
    NotFinite {
        /// Which figure.
        what: String,
        /// Its value.
        value: f64,
    },
}
