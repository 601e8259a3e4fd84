//! Every parameter of the control law, with the defaults that work on the LWR4 (docs/ARCHITECTURE.md D9).

use crate::joint_limits::LimitsSpec;
use crate::ordering::Thresholds;
use crate::tasks::OrientationTarget;
use priority::{Damping, SolverKind};

/// The nonlinear repulsive gain of eq. (6):
/// v(P, O) = V_max / (1 + exp((||P - O|| (2 / rho) - 1) alpha)),
/// with ||P - O|| read as the distance from P to the obstacle's surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Repulsion {
    /// V_max, m/s.
    pub v_max: f64,
    /// rho, m: the gain is V_max / 2 at distance rho / 2.
    pub rho: f64,
    /// alpha: steepness.
    pub alpha: f64,
}

impl Repulsion {
    /// eq. (6). Finite for every finite distance (the exponent is clamped).
    pub fn gain(&self, distance: f64) -> f64 {
        let exponent = ((distance * (2.0 / self.rho) - 1.0) * self.alpha).min(700.0);
        self.v_max / (1.0 + exponent.exp())
    }
}

impl Default for Repulsion {
    fn default() -> Self {
        Self {
            v_max: 0.5,
            rho: 0.25,
            alpha: 6.0,
        }
    }
}

/// Which tasks the collision rows enter the stack as (§4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Policy {
    /// Control-point tasks are always in the stack (the report's first algorithm).
    Always,
    /// A control-point task is inserted only while its point is in the dangerous (or critical)
    /// region, and removed when it leaves (the report's second algorithm).
    #[default]
    OnDanger,
}

priority::vocabulary!(Policy, "policy", [
    Policy::Always => "always",
    Policy::OnDanger => "on-danger",
]);
#[cfg(feature = "serde")]
priority::vocabulary_serde!(Policy);

/// How the elevation task of §2.2 pairs its Jacobian with its error. docs/ARCHITECTURE.md D3: eq. (8) is the
/// Jacobian of d_l = cos(phi), not of phi.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ElevationMode {
    /// J = d phi / dq (eq. (7) with its factor -1/sqrt(1 - d_l^2)), b = -K_p2 phi: converges as
    /// exp(-K_p2 t). Taken literally it chatters at about 1e-3 rad where the cone singularity
    /// flips the gradient; below sin(phi) = `elevation_smoothing` the row and b are therefore
    /// eq. (8) and K_p2 phi sin(phi) divided by that constant instead of by sin(phi).
    #[default]
    Phi,
    /// J = eq. (8) = d cos(phi) / dq, b = K_p2 (1 - cos phi): smooth, but stalls near phi = 0.
    CosPhi,
    /// The report read literally: J = eq. (8) with b = K_p2 (0 - phi). Inconsistent: it drives
    /// the axis away from vertical. Kept only to show that it diverges.
    Literal,
    /// No elevation task (a robot without a forearm axis to hold vertical): the task is never
    /// in the stack and `elevation_from` / `elevation_to` are not looked up.
    Off,
}

priority::vocabulary!(ElevationMode, "elevation mode", [
    ElevationMode::Phi => "phi",
    ElevationMode::CosPhi => "cos-phi",
    ElevationMode::Literal => "literal",
    ElevationMode::Off => "off",
]);
#[cfg(feature = "serde")]
priority::vocabulary_serde!(ElevationMode);

/// A point (or a segment) on the arm whose distance to the obstacles is a collision task
/// (eq. (10)). The offsets are in the frame of `link`.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlPointSpec {
    /// Name of the point in logs and records.
    pub name: String,
    /// The link whose frame the point is fixed in.
    pub link: String,
    /// Position in the link frame (m); the segment's start when `to` is set.
    pub offset: [f64; 3],
    /// If set, the control point slides on the segment `offset`-`to` of `link` and sits at the
    /// segment's closest point to the nearest obstacle each tick (a whole link covered).
    pub to: Option<[f64; 3]>,
    /// If true, the control point is the point of `link`'s collision geometry closest to its
    /// nearest obstacle, found each tick by [`crate::ObstacleField::closest_to_link`]
    /// (`offset` and `to` unused); where the field knows no geometry for the link, the link
    /// frame's origin.
    pub whole_link: bool,
}

impl ControlPointSpec {
    /// A point fixed at `offset` in the frame of `link`.
    pub fn point(name: &str, link: &str, offset: [f64; 3]) -> Self {
        Self {
            name: name.into(),
            link: link.into(),
            offset,
            to: None,
            whole_link: false,
        }
    }

    /// The whole collision geometry of `link` (see [`ControlPointSpec::whole_link`]).
    pub fn link_geometry(name: &str, link: &str) -> Self {
        Self {
            whole_link: true,
            ..Self::point(name, link, [0.0; 3])
        }
    }

    /// A segment of `link` from `from` to `to` (link frame); each tick its point nearest the
    /// obstacle is the control point.
    pub fn segment(name: &str, link: &str, from: [f64; 3], to: [f64; 3]) -> Self {
        Self {
            name: name.into(),
            link: link.into(),
            offset: from,
            to: Some(to),
            whole_link: false,
        }
    }

    /// The report's control points (§2.3.1) beside the end-effector: the elbow (origin of DH
    /// frame 4, i.e. of `link_4`) and the point 0.2 m along the upper arm (in `link_3`).
    pub fn report_set() -> Vec<Self> {
        vec![
            Self::point("elbow", "link_4", [0.0; 3]),
            Self::point("upper_arm", "link_3", [0.0, 0.0, 0.2]),
        ]
    }

    /// The report's set plus the forearm (docs/ARCHITECTURE.md D5: the report leaves it bare), as a segment
    /// on the forearm axis of `link_5` from just past the elbow to the wrist.
    pub fn default_set() -> Vec<Self> {
        let mut set = Self::report_set();
        set.push(Self::segment(
            "forearm",
            "link_5",
            [0.0, 0.0, 0.08],
            [0.0, 0.0, 0.39],
        ));
        set
    }
}

/// One task of a declared stack ([`ControllerConfig::tasks`]); `link: None` is the
/// configuration's `ee_link` (with its `ee_offset` for the point tasks).
#[derive(Clone, Debug, PartialEq)]
pub enum TaskSpec {
    /// [`crate::PositionTask`] on the controller's path.
    Position {
        /// Task name in logs.
        name: String,
        /// Frame of the point.
        link: Option<String>,
        /// The point in that frame (m); `None`: `ee_offset`.
        offset: Option<[f64; 3]>,
        /// K_p (1/s).
        kp: f64,
    },
    /// [`crate::PoseTask`]: position on the controller's path, orientation on `orientation`.
    Pose {
        /// Task name in logs.
        name: String,
        /// The frame.
        link: Option<String>,
        /// The point in that frame (m); `None`: `ee_offset`.
        offset: Option<[f64; 3]>,
        /// Position gain (1/s).
        kp: f64,
        /// Orientation gain (1/s).
        kp_orientation: f64,
        /// What the orientation follows.
        orientation: OrientationTarget,
    },
    /// [`crate::OrientationTask`].
    Orientation {
        /// Task name in logs.
        name: String,
        /// The frame.
        link: Option<String>,
        /// Gain (1/s).
        kp: f64,
        /// What the orientation follows.
        orientation: OrientationTarget,
    },
    /// [`crate::ElevationTask`] with the configuration's mode and smoothing.
    Elevation {
        /// Task name in logs.
        name: String,
        /// Frames whose origins span the axis; `None`: `elevation_from` / `elevation_to`.
        from: Option<String>,
        /// See `from`.
        to: Option<String>,
        /// K_p2 (1/s).
        kp: f64,
    },
    /// [`crate::PostureTask`].
    Posture {
        /// Task name in logs.
        name: String,
        /// Joint names; `None`: every joint.
        joints: Option<Vec<String>>,
        /// Target, one value per joint; `None`: the configuration at the first tick.
        q: Option<Vec<f64>>,
        /// Gain (1/s).
        kp: f64,
    },
    /// [`crate::PostureTask::centering`].
    JointCentering {
        /// Task name in logs.
        name: String,
        /// Gain (1/s).
        kp: f64,
    },
}

impl TaskSpec {
    /// The task's name in logs.
    pub fn name(&self) -> &str {
        match self {
            TaskSpec::Position { name, .. }
            | TaskSpec::Pose { name, .. }
            | TaskSpec::Orientation { name, .. }
            | TaskSpec::Elevation { name, .. }
            | TaskSpec::Posture { name, .. }
            | TaskSpec::JointCentering { name, .. } => name,
        }
    }
}

/// All parameters of a [`crate::Controller`].
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    /// Link whose frame carries the end-effector point, and the point's offset in it.
    pub ee_link: String,
    /// The end-effector point in the frame of `ee_link` (m).
    pub ee_offset: [f64; 3],
    /// The two frames whose origins span the elevation axis p = p_to - p_from (§2.2: the
    /// origins of DH frames 4 and 5, i.e. of `link_5` and `link_6`).
    pub elevation_from: String,
    /// The link whose origin ends the elevation axis (§2.2: p5 − p4).
    pub elevation_to: String,
    /// How the elevation error is paired with its Jacobian (docs/ARCHITECTURE.md D3).
    pub elevation_mode: ElevationMode,
    /// s0 of [`ElevationMode::Phi`]: below sin(phi) = s0 the row is eq. (8) / s0 (smooth at
    /// phi = 0); 0 gives eq. (7) everywhere.
    pub elevation_smoothing: f64,
    /// The control points of §2.3.1, each with a 1-row collision task.
    pub control_points: Vec<ControlPointSpec>,
    /// K_p1, 1/s (eq. 4).
    pub kp_ee: f64,
    /// K_p2, 1/s (eq. 9).
    pub kp_elevation: f64,
    /// Repulsive feed-forward of the end-effector (eqs. 5-6).
    pub repulsion_ee: Repulsion,
    /// Repulsive task velocity of the control points (eq. 10).
    pub repulsion_cp: Repulsion,
    /// D: closer than this is critical, m.
    pub critical: f64,
    /// d: closer than this (and not critical) is dangerous, m.
    pub dangerous: f64,
    /// Hysteresis band on leaving a region, m.
    pub hysteresis: f64,
    /// Insertion policy of the control-point tasks (§4).
    pub policy: Policy,
    /// The priority solver.
    pub solver: SolverKind,
    /// Damping of every pivot block. Default lambda_max 0.07 (threshold 0.099): measured in the
    /// kinematic loop with a ball beside the elbow, 0.035 let the always policy command the
    /// wrist past its velocity limit (scale 0.12, 0.12 m tracking error); 0.07 kept the scale
    /// above 0.74 and the error near 1 mm; 0.15 over-damped the end-effector (1 cm).
    pub damping: Damping,
    /// Control period, s: used to keep the next position inside the joint limits.
    pub dt: f64,
    /// How fast a joint may approach its position limit: |q_dot| <= gain (distance to limit), 1/s.
    pub limit_gain: f64,
    /// A margin kept from each position limit, rad.
    pub limit_margin: f64,
    /// Acceleration and jerk limits (the scene's `[limits]`); the default is the LWR4's
    /// ([`LimitsSpec::lwr4`]).
    pub limits: LimitsSpec,
    /// Time over which a reordering (a task inserted, removed or moved) blends the old
    /// order's solution into the new one's, s; 0 switches instantly (the report's behaviour).
    pub transition: f64,
    /// Joint centring below the whole stack, 1/s: [`crate::PostureTask::centering`] with this
    /// gain as the bounded solve's rest, `q_dot = -posture_gain (q - q_centre)` in what every
    /// task leaves free (not rows of the stack: nothing logged); 0: none (the minimum-norm
    /// solution).
    pub posture_gain: f64,
    /// The declared stack, in base order, before the collision tasks of `control_points`;
    /// `None`: the report's stack (end-effector position, elevation) with `kp_ee`,
    /// `kp_elevation`.
    pub tasks: Option<Vec<TaskSpec>>,
}

impl ControllerConfig {
    /// D, d and the hysteresis band of §3.
    pub fn thresholds(&self) -> Thresholds {
        Thresholds {
            critical: self.critical,
            dangerous: self.dangerous,
            hysteresis: self.hysteresis,
        }
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            ee_link: "flange".into(),
            ee_offset: [0.0; 3],
            elevation_from: "link_5".into(),
            elevation_to: "link_6".into(),
            elevation_mode: ElevationMode::default(),
            elevation_smoothing: 0.05,
            control_points: ControlPointSpec::default_set(),
            kp_ee: 4.0,
            kp_elevation: 2.0,
            repulsion_ee: Repulsion::default(),
            repulsion_cp: Repulsion::default(),
            critical: 0.1,
            dangerous: 0.2,
            hysteresis: 0.01,
            policy: Policy::default(),
            solver: SolverKind::Tpm,
            damping: Damping::with_lambda_max(0.07),
            dt: 0.001,
            limit_gain: 10.0,
            limit_margin: 0.02,
            limits: LimitsSpec::lwr4(),
            transition: 0.1,
            posture_gain: 0.0,
            tasks: None,
        }
    }
}
