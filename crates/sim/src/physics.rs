//! The Rapier world: the arm as a reduced-coordinate multibody built from the URDF, the
//! obstacles as fixed or kinematic rigid bodies, one joint motor per joint, and arm–obstacle
//! contacts counted from Rapier's narrow phase.
//!
//! Model. The chain's base link is fixed at the world origin. Each moving joint of the chain
//! makes one multibody link; links hanging below a body through fixed joints (a flange, a tool)
//! are folded into it: their collision shapes move with it and their mass and inertia are added
//! to it (parallel-axis theorem). Colliders carry no density: masses come only from the URDF
//! `<inertial>` (centre of mass at the inertial origin, tensor in the inertial frame).
//! Arm colliders interact with obstacle colliders only (collision groups): no self-contacts,
//! no contacts between adjacent links.
//!
//! Units and frames: SI, world z up; Rapier's own math types (glam) stay inside this file.

use crate::error::SimError;
use crate::obstacles::{ObstacleSpec, ToParry, iso_to_pose, pose_to_iso, y_to_z};
use kinematics::Chain;
use kinematics::urdf::{Geometry, JointKind, Limit, Robot, Shape};
use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};
use parry3d_f64::math::{Matrix, Pose, Vector};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::SharedShape;
use parry3d_f64::transformation::vhacd::VHACDParameters;
use rapier3d_f64::dynamics::{
    GenericJoint, JointAxesMask, JointAxis, MassProperties, MotorModel, MultibodyIndex,
    RigidBodyBuilder, RigidBodyHandle,
};
use rapier3d_f64::geometry::{
    ActiveCollisionTypes, ColliderBuilder, ColliderHandle, Group, InteractionGroups,
    InteractionTestMode,
};
use rapier3d_f64::pipeline::PhysicsWorld as RapierWorld;

/// How each joint motor follows the commanded joint rate `qdot_cmd`. Both are force-based
/// Rapier motors (gains in N m per rad, N m s per rad), saturated at the URDF effort limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MotorMode {
    /// Velocity servo: tau = damping (qdot_cmd - qdot). A gravity load needs a rate error
    /// tau_g / damping, which integrates into a position drift.
    Velocity {
        /// Gain on the rate error (N m s/rad).
        damping: f64,
    },
    /// Position-plus-velocity servo on the integrated command q_ref = q0 + sum qdot_cmd dt:
    /// tau = stiffness (q_ref - q) + damping (qdot_cmd - qdot). No drift: the position error
    /// stays bounded by tau_g / stiffness. q_ref is clamped to the joint limits; it keeps
    /// running while an obstacle blocks the arm, which then pushes with up to its effort limit.
    PositionVelocity {
        /// Gain on the position error (N m/rad).
        stiffness: f64,
        /// Gain on the rate error (N m s/rad).
        damping: f64,
    },
}

/// Physics parameters. `Default` is the setting the tests and the README figures use:
/// dt 1 ms, gravity -9.81 along z, the position-plus-velocity motor with stiffness 1e6 N m/rad
/// and damping 1e3 N m s/rad, one solver iteration. Measured on the LWR4 with gravity, 10 s:
/// |q - q_int| <= 4.8e-5 rad (hold, constant rate and sine commands), against 2.9e-2 to
/// 7.1e-2 rad of drift for a velocity motor of factor 1e4 (`tests/physics.rs`,
/// `motor_modes_measured`). One solver iteration tracks better than four (4 s sine, stiffness
/// 1e6, damping 1e4: 9.4e-5 against 2.0e-4 rad) at half the step time (20 against 40 us);
/// contact penetration is the same (1.1–1.2 mm).
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsConfig {
    /// Physics step (s).
    pub dt: f64,
    /// Gravity, world frame (m/s^2).
    pub gravity: [f64; 3],
    /// How each joint's motor follows the command.
    pub motor: MotorMode,
    /// Viscous joint damping (N m s/rad) on every joint (Rapier's default is 0.1).
    pub joint_damping: f64,
    /// Rapier solver iterations per step.
    pub solver_iterations: usize,
    /// A contact point whose signed distance is at most this (m) counts as touching.
    pub contact_tolerance: f64,
    /// Hysteresis (m): a touching (link, obstacle) pair counts a new contact event only after
    /// it has been more than `contact_tolerance + contact_release` apart, so a link grazing a
    /// surface is one contact, not one per step.
    pub contact_release: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            dt: 0.001,
            gravity: [0.0, 0.0, -9.81],
            motor: MotorMode::PositionVelocity {
                stiffness: 1e6,
                damping: 1e3,
            },
            joint_damping: 0.0,
            solver_iterations: 1,
            contact_tolerance: 0.0,
            contact_release: 1e-3,
        }
    }
}

impl PhysicsConfig {
    fn validate(&self) -> Result<(), SimError> {
        let bad = |reason: String| Err(SimError::InvalidPhysicsConfig { reason });
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad(format!("dt must be positive and finite, got {}", self.dt));
        }
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return bad(format!("gravity must be finite, got {:?}", self.gravity));
        }
        let gains: &[f64] = match &self.motor {
            MotorMode::Velocity { damping } => &[*damping],
            MotorMode::PositionVelocity { stiffness, damping } => &[*stiffness, *damping],
        };
        if gains.iter().any(|g| !(g.is_finite() && *g >= 0.0)) || gains.iter().all(|g| *g == 0.0) {
            return bad(format!(
                "motor gains must be finite, >= 0, not all 0: {:?}",
                self.motor
            ));
        }
        if !(self.joint_damping.is_finite() && self.joint_damping >= 0.0) {
            return bad(format!(
                "joint_damping must be >= 0, got {}",
                self.joint_damping
            ));
        }
        if self.solver_iterations == 0 {
            return bad("solver_iterations must be at least 1".into());
        }
        if !self.contact_tolerance.is_finite() {
            return bad("contact_tolerance must be finite".into());
        }
        if !(self.contact_release.is_finite() && self.contact_release >= 0.0) {
            return bad(format!(
                "contact_release must be >= 0, got {}",
                self.contact_release
            ));
        }
        Ok(())
    }
}

/// Arm–obstacle contacts since the start of the run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ContactStats {
    /// Contact starts: a (link, obstacle) pair going from apart (by more than the release
    /// band) to touching.
    pub events: usize,
    /// Steps at the end of which some link touched some obstacle.
    pub ticks_in_contact: usize,
    /// Some link touches some obstacle after the last step.
    pub touching_now: bool,
    /// Deepest penetration seen (m, >= 0).
    pub max_penetration: f64,
    /// The first contact: (time, link name, obstacle name).
    pub first: Option<(f64, String, String)>,
}

// ---------------------------------------------------------------------------------------------
// The arm model: URDF links grouped into bodies, one per moving chain joint.

#[derive(Clone, Debug)]
struct JointModel {
    name: String,
    kind: JointKind,
    parent_body: usize,
    /// Joint frame in the parent body frame.
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    limit: Option<Limit>,
}

impl JointModel {
    /// Child body frame in the parent body frame at joint position `q`.
    fn transform(&self, q: f64) -> Isometry3<f64> {
        kinematics::urdf::joint_transform(self.kind, &self.origin, &self.axis, q)
    }

    /// Position limits (infinite for continuous joints or without `<limit>`).
    fn bounds(&self) -> (f64, f64) {
        match (self.kind, self.limit) {
            (JointKind::Continuous, _) | (_, None) => (f64::NEG_INFINITY, f64::INFINITY),
            (_, Some(l)) => (l.lower, l.upper),
        }
    }
}

#[derive(Clone)]
struct CollisionModel {
    /// Index into `ArmModel::links`.
    link: usize,
    /// Shape pose in the body frame (the URDF origin and the parry shape's own local pose).
    origin: Pose,
    shape: SharedShape,
    /// The shape of the distance queries: the collider's, or its hull where the collider is a
    /// decomposition ([`collision_shape`]).
    query: SharedShape,
}

impl std::fmt::Debug for CollisionModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionModel")
            .field("link", &self.link)
            .field("origin", &self.origin)
            .finish_non_exhaustive()
    }
}

#[derive(Clone, Debug)]
struct BodyModel {
    /// None for the fixed base body.
    joint: Option<JointModel>,
    mass: f64,
    /// Centre of mass, body frame.
    com: Point3<f64>,
    /// Inertia about the centre of mass, body axes.
    inertia: Matrix3<f64>,
}

/// The physics arm as the URDF and the chain make it: one body per moving chain joint (the
/// links fixed below it and the branches off the chain held at rest folded in), their masses,
/// centres of mass and inertias, and their collision shapes (a mesh as its convex hull, or a
/// convex decomposition where the hull is too coarse: [`COARSE_HULL`]). Building it is the
/// costly part of a run's start-up on a mesh arm (the decompositions), so it is built once
/// ([`ArmModel::new`]) and shared by [`PhysicsWorld::with_model`], [`ArmGeometry::of`],
/// [`ArmModel::intersections`], [`ArmModel::holding_torques`] and
/// [`ArmModel::effort_shortfalls`]; a clone shares the shapes.
#[derive(Clone, Debug)]
pub struct ArmModel {
    bodies: Vec<BodyModel>,
    /// Every URDF link simulated: name, body, pose in the body frame.
    links: Vec<(String, usize, Isometry3<f64>)>,
    collisions: Vec<CollisionModel>,
    /// The chain's base link and moving joints ([`chain_layout`]) the model was built for.
    base: String,
    chain_joints: Vec<String>,
}

/// The chain's base link (its first frame) and moving joints in chain order.
fn chain_layout(chain: &Chain) -> (String, Vec<String>) {
    let base = chain
        .frames()
        .first()
        .map_or(String::new(), |f| f.name.clone());
    (
        base,
        chain.joints().iter().map(|j| j.name.clone()).collect(),
    )
}

impl ArmModel {
    /// The arm of `robot` along `chain` (meshes must have been loaded). Errors: a chain the
    /// URDF tree does not hold as a serial chain, a mesh that was not loaded or is flat, a moving
    /// link without mass or with a negative principal moment of inertia.
    pub fn new(robot: &Robot, chain: &Chain) -> Result<Self, SimError> {
        let (base, joints) = chain_layout(chain);
        Self::build(robot, &base, &joints)
    }

    /// The model for `chain`, or the error that it was built for another chain.
    pub(crate) fn for_chain(&self, chain: &Chain) -> Result<&Self, SimError> {
        let (base, joints) = chain_layout(chain);
        if base == self.base && joints == self.chain_joints {
            Ok(self)
        } else {
            Err(SimError::ArmModel {
                reason: format!(
                    "the arm model was built for the chain from `{}` over {:?}, not from `{base}` over {joints:?}",
                    self.base, self.chain_joints
                ),
            })
        }
    }

    fn build(robot: &Robot, base: &str, chain_joints: &[String]) -> Result<Self, SimError> {
        if robot.link(base).is_none() {
            return Err(SimError::ArmModel {
                reason: format!("base link `{base}` is not in the URDF"),
            });
        }
        let n = chain_joints.len();
        let mut bodies: Vec<Option<BodyModel>> = vec![None; n + 1];
        bodies[0] = Some(BodyModel {
            joint: None,
            mass: 0.0,
            com: Point3::origin(),
            inertia: Matrix3::zeros(),
        });
        let mut links = vec![(base.to_string(), 0usize, Isometry3::identity())];
        // Depth-first from the base; `links` doubles as the visited list (URDF is a tree).
        let mut stack = vec![0usize];
        while let Some(li) = stack.pop() {
            let (pname, pbody, ppose) = links[li].clone();
            for j in robot.joints.iter().filter(|j| j.parent == pname) {
                if links.iter().any(|(l, _, _)| *l == j.child) {
                    return Err(SimError::ArmModel {
                        reason: format!("link `{}` is reached twice", j.child),
                    });
                }
                let (body, pose) = if j.kind == JointKind::Fixed {
                    (pbody, ppose * j.origin)
                } else if let Some(k) = chain_joints.iter().position(|c| *c == j.name) {
                    bodies[k + 1] = Some(BodyModel {
                        joint: Some(JointModel {
                            name: j.name.clone(),
                            kind: j.kind,
                            parent_body: pbody,
                            origin: ppose * j.origin,
                            axis: j.axis,
                            limit: j.limit,
                        }),
                        mass: 0.0,
                        com: Point3::origin(),
                        inertia: Matrix3::zeros(),
                    });
                    (k + 1, Isometry3::identity())
                } else {
                    // Off the chain (a gripper finger): held at its rest position, rigid.
                    (pbody, ppose * j.transform(j.rest_position()))
                };
                links.push((j.child.clone(), body, pose));
                stack.push(links.len() - 1);
            }
        }
        let mut bodies: Vec<BodyModel> = bodies
            .into_iter()
            .enumerate()
            .map(|(k, b)| {
                b.ok_or_else(|| SimError::ArmModel {
                    reason: format!(
                        "chain joint `{}` is not below base link `{base}`",
                        chain_joints[k - 1]
                    ),
                })
            })
            .collect::<Result<_, _>>()?;
        // Joint k's parent must be body k (a serial chain, joints in chain order).
        for (k, b) in bodies.iter().enumerate().skip(1) {
            let parent = b.joint.as_ref().map_or(0, |j| j.parent_body);
            if parent != k - 1 {
                return Err(SimError::ArmModel {
                    reason: format!("chain joint `{}` is out of order", chain_joints[k - 1]),
                });
            }
        }

        let mut collisions = Vec::new();
        for (li, (name, body, pose)) in links.iter().enumerate() {
            let link = robot
                .link(name)
                .expect("links were taken from the URDF joints");
            for g in &link.collisions {
                let (shape, local, query) =
                    collision_shape(g).map_err(|reason| SimError::ArmModel {
                        reason: format!("link `{name}`: {reason}"),
                    })?;
                collisions.push(CollisionModel {
                    link: li,
                    origin: iso_to_pose(&(pose * g.origin)) * local,
                    shape,
                    query,
                });
            }
            if let Some(inertial) = &link.inertial {
                // The fixed base body's mass is not simulated.
                if let Some(moment) = inertial.negative_moment().filter(|_| *body > 0) {
                    return Err(SimError::LinkInertia {
                        link: name.clone(),
                        moment,
                    });
                }
                add_inertial(&mut bodies[*body], pose, inertial);
            }
        }
        if let Some(k) =
            (1..bodies.len()).find(|&k| !bodies[k].mass.is_finite() || bodies[k].mass <= 0.0)
        {
            return Err(SimError::LinkMass {
                link: links
                    .iter()
                    .find(|l| l.1 == k)
                    .map_or("?", |l| l.0.as_str())
                    .to_string(),
            });
        }
        Ok(ArmModel {
            bodies,
            links,
            collisions,
            base: base.to_string(),
            chain_joints: chain_joints.to_vec(),
        })
    }

    fn dof(&self) -> usize {
        self.bodies.len() - 1
    }

    fn joint(&self, i: usize) -> &JointModel {
        self.bodies[i + 1]
            .joint
            .as_ref()
            .expect("moving bodies have a joint")
    }

    /// [`ArmModel::holding_torques`] with the body frames at `poses` ([`ArmModel::body_poses`]),
    /// into `out` (one per joint). Allocates nothing.
    fn holding_torques_into(&self, poses: &[Isometry3<f64>], g: &Vector3<f64>, out: &mut [f64]) {
        for (i, tau) in out.iter_mut().enumerate().take(self.dof()) {
            let j = self.joint(i);
            let frame = poses[j.parent_body] * j.origin;
            let (o, a) = (
                frame.translation.vector,
                frame.rotation * j.axis.into_inner(),
            );
            // Body b hangs below joint i exactly when b > i (a serial chain, checked in `new`).
            let below = self.bodies[i + 1..].iter().zip(&poses[i + 1..]);
            let sum = match j.kind {
                JointKind::Prismatic => below.map(|(b, _)| g * b.mass).sum::<Vector3<f64>>(),
                _ => below
                    .map(|(b, pose)| ((pose * b.com).coords - o).cross(&(g * b.mass)))
                    .sum::<Vector3<f64>>(),
            };
            *tau = -a.dot(&sum);
        }
    }

    /// Body frames in the world at joint positions `q` (forward kinematics of the model).
    fn body_poses(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        out[0] = Isometry3::identity();
        for i in 0..self.dof() {
            let j = self.joint(i);
            out[i + 1] = out[j.parent_body] * j.transform(q[i]);
        }
    }

    /// Links whose collision shapes intersect an obstacle at joint positions `q0`, as (link,
    /// obstacle) pairs; a scene with any is invalid. Meshes count as their convex hulls (or
    /// decompositions). A `q0` of the wrong length, not finite or outside the limits gives the
    /// error instead.
    pub fn intersections(
        &self,
        q0: &[f64],
        obstacles: &[ObstacleSpec],
    ) -> Result<Vec<(String, String)>, SimError> {
        check_q(self, q0)?;
        let mut poses = vec![Isometry3::identity(); self.bodies.len()];
        self.body_poses(q0, &mut poses);
        let mut out: Vec<(String, String)> = Vec::new();
        for o in obstacles {
            let (oshape, olocal) = o.shape.to_parry();
            let opose = iso_to_pose(&o.pose_at(0.0)) * olocal;
            for c in &self.collisions {
                let (link, body, _) = &self.links[c.link];
                let pose = iso_to_pose(&poses[*body]) * c.origin;
                let hit = intersection_test(&pose, &*c.shape, &opose, &*oshape)
                    .map(|r| r.intersecting)
                    .unwrap_or(false);
                if hit && !out.iter().any(|(l, n)| l == link && *n == o.name) {
                    out.push((link.clone(), o.name.clone()));
                }
            }
        }
        Ok(out)
    }

    /// The torque (N m; N for a prismatic joint) each chain joint's motor must exert to hold
    /// the arm still at `q` under `gravity` (m/s^2): see [`holding_torques`]. A `q` of the wrong
    /// length, not finite or outside the limits gives the error instead.
    pub fn holding_torques(&self, q: &[f64], gravity: [f64; 3]) -> Result<Vec<f64>, SimError> {
        check_q(self, q)?;
        let mut poses = vec![Isometry3::identity(); self.bodies.len()];
        self.body_poses(q, &mut poses);
        let mut tau = vec![0.0; self.dof()];
        self.holding_torques_into(&poses, &Vector3::from(gravity), &mut tau);
        Ok(tau)
    }

    /// The chain joints that cannot hold the arm still at `q` under `gravity` within their URDF
    /// effort limit: see [`effort_shortfalls`].
    pub fn effort_shortfalls(
        &self,
        q: &[f64],
        gravity: [f64; 3],
    ) -> Result<Vec<EffortShortfall>, SimError> {
        let tau = self.holding_torques(q, gravity)?;
        Ok((0..self.dof())
            .map(|i| self.joint(i))
            .zip(tau)
            .filter_map(|(j, t)| {
                let limit = motor_max_force(j.limit);
                (limit < f64::MAX && t.abs() > limit).then(|| EffortShortfall {
                    joint: j.name.clone(),
                    needed: t.abs(),
                    limit,
                    unit: effort_unit(j.kind),
                })
            })
            .collect())
    }
}

/// Adds a link's `<inertial>` to `b`, the link's frame at `pose` in the body frame.
fn add_inertial(b: &mut BodyModel, pose: &Isometry3<f64>, inertial: &kinematics::Inertial) {
    let frame = pose * inertial.origin;
    let r = frame.rotation.to_rotation_matrix().into_inner();
    add_mass(
        b,
        inertial.mass,
        frame * Point3::origin(),
        r * inertial.inertia * r.transpose(),
    );
}

/// Adds a point mass `m` at `c` with inertia `inertia` (about `c`, body axes) to `b`.
fn add_mass(b: &mut BodyModel, m: f64, c: Point3<f64>, inertia: Matrix3<f64>) {
    if m <= 0.0 {
        return;
    }
    let total = b.mass + m;
    let com = Point3::from((b.com.coords * b.mass + c.coords * m) / total);
    let shift = |mass: f64, d: Vector3<f64>| {
        (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mass
    };
    b.inertia = b.inertia + shift(b.mass, b.com - com) + inertia + shift(m, c - com);
    b.mass = total;
    b.com = com;
}

fn na_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn na_mat(m: &Matrix3<f64>) -> Matrix {
    Matrix::from_cols(
        na_vec(&m.column(0).into_owned()),
        na_vec(&m.column(1).into_owned()),
        na_vec(&m.column(2).into_owned()),
    )
}

/// A hull more than this times the volume of its (closed) mesh is too coarse: a link with a
/// waist, such as the UR5's upper arm and forearm, whose hull fills the waist.
pub const COARSE_HULL: f64 = 1.25;

/// A URDF collision geometry as a parry shape plus its pose in the geometry's frame, and the
/// shape of the distance queries. A mesh becomes the convex hull of its vertices (loaded by
/// `kinematics::load_meshes`), or, where that hull is too coarse ([`COARSE_HULL`]), a convex
/// decomposition for the collider (parry's V-HACD at a voxel resolution of 32: a compound of
/// hulls of the mesh's parts) while the distance queries keep the hull: the point of a convex
/// shape nearest an obstacle moves continuously with the arm, which the collision task's
/// Jacobian needs, where a compound's jumps from part to part.
pub(crate) fn collision_shape(g: &Geometry) -> Result<(SharedShape, Pose, SharedShape), String> {
    if let Shape::Mesh { filename, .. } = &g.shape {
        let mesh = g
            .mesh
            .as_ref()
            .ok_or_else(|| format!("mesh `{filename}` (line {}) was not loaded", g.line))?;
        let points: Vec<Vector> = mesh
            .vertices
            .iter()
            .map(|v| Vector::new(v.x, v.y, v.z))
            .collect();
        let hull = SharedShape::convex_hull(&points).ok_or_else(|| {
            format!(
                "mesh `{filename}` (line {}, {}) is flat: it has no convex hull",
                g.line,
                mesh.path.display()
            )
        })?;
        let volume = enclosed_volume(mesh);
        if volume > 0.0 && hull.mass_properties(1.0).mass() > COARSE_HULL * volume {
            let params = VHACDParameters {
                resolution: 32,
                ..VHACDParameters::default()
            };
            let parts =
                SharedShape::convex_decomposition_with_params(&points, &mesh.triangles, &params);
            return Ok((parts, Pose::IDENTITY, hull));
        }
        return Ok((hull.clone(), Pose::IDENTITY, hull));
    }
    let (shape, pose) = urdf_shape(&g.shape).expect("meshes handled above");
    Ok((shape.clone(), pose, shape))
}

/// The volume a closed triangle mesh encloses (divergence theorem: the signed volumes of the
/// tetrahedra from the origin to each triangle); not meaningful for an open mesh.
pub(crate) fn enclosed_volume(mesh: &kinematics::MeshData) -> f64 {
    let v = &mesh.vertices;
    let signed: f64 = mesh
        .triangles
        .iter()
        .map(|t| {
            let (a, b, c) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
            a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
        })
        .sum();
    signed.abs()
}

/// A URDF primitive shape as parry shape plus its pose in the shape's frame.
fn urdf_shape(shape: &Shape) -> Option<(SharedShape, Pose)> {
    Some(match *shape {
        Shape::Box { size } => (
            SharedShape::cuboid(size.x / 2.0, size.y / 2.0, size.z / 2.0),
            Pose::IDENTITY,
        ),
        Shape::Cylinder { radius, length } => {
            (SharedShape::cylinder(length / 2.0, radius), y_to_z())
        }
        Shape::Sphere { radius } => (SharedShape::ball(radius), Pose::IDENTITY),
        Shape::Capsule { radius, length } => {
            (SharedShape::capsule_z(length / 2.0, radius), Pose::IDENTITY)
        }
        Shape::Mesh { .. } => return None,
    })
}

fn check_q(model: &ArmModel, q: &[f64]) -> Result<(), SimError> {
    if q.len() != model.dof() {
        return Err(SimError::JointCount {
            expected: model.dof(),
            got: q.len(),
        });
    }
    for (i, &qi) in q.iter().enumerate() {
        let j = model.joint(i);
        let (lo, hi) = j.bounds();
        if !qi.is_finite() || qi < lo || qi > hi {
            return Err(SimError::JointOutOfLimits {
                joint: j.name.clone(),
                value: qi,
                lower: lo,
                upper: hi,
            });
        }
    }
    Ok(())
}

/// The collision geometry of every moving link of the arm, for distance queries (the
/// controller's whole-arm control points): per chain frame that a moving joint moves directly,
/// the shapes of its body (its own, those of the links fixed to it, and those of branches off
/// the chain held at rest) in that frame, as one parry shape (a compound for several).
#[derive(Clone, Default)]
pub struct ArmGeometry {
    /// Indexed by the chain frame index; `None` for frames without a body of their own.
    pub(crate) links: Vec<Option<LinkShape>>,
}

#[derive(Clone)]
pub(crate) struct LinkShape {
    pub(crate) shape: SharedShape,
    /// Bounding sphere in the link frame.
    pub(crate) center: Vector,
    pub(crate) radius: f64,
}

impl std::fmt::Debug for ArmGeometry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let with: Vec<usize> = (0..self.links.len())
            .filter(|&i| self.links[i].is_some())
            .collect();
        f.debug_struct("ArmGeometry")
            .field("frames_with_geometry", &with)
            .finish()
    }
}

impl ArmGeometry {
    /// The arm of `robot` along `chain` (meshes must have been loaded): [`ArmGeometry::of`] a
    /// model built for it.
    pub fn new(robot: &Robot, chain: &Chain) -> Result<Self, SimError> {
        Self::of(&ArmModel::new(robot, chain)?, chain)
    }

    /// The link shapes of `model` (built for `chain`: else the error), sharing its shapes.
    pub fn of(model: &ArmModel, chain: &Chain) -> Result<Self, SimError> {
        let model = model.for_chain(chain)?;
        let mut links = vec![None; chain.frames().len()];
        for (k, joint) in chain.joints().iter().enumerate() {
            let frame = chain
                .frame(&joint.child_link)
                .expect("a joint's child is a chain frame");
            let parts: Vec<(Pose, SharedShape)> = model
                .collisions
                .iter()
                .filter(|c| model.links[c.link].1 == k + 1)
                .map(|c| (c.origin, c.query.clone()))
                .collect();
            let shape = match &parts[..] {
                [] => continue,
                [(pose, shape)] if *pose == Pose::IDENTITY => shape.clone(),
                _ => SharedShape::compound(parts),
            };
            let sphere = shape.compute_local_bounding_sphere();
            links[frame.index()] = Some(LinkShape {
                shape,
                center: sphere.center,
                radius: sphere.radius,
            });
        }
        Ok(ArmGeometry { links })
    }

    /// Chain frames (by index) that have collision geometry of their own.
    pub fn frames(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.links.len()).filter(|&i| self.links[i].is_some())
    }
}

/// Arm links whose collision shapes intersect an obstacle at joint positions `q0`, as
/// (link, obstacle) pairs; a scene with any is invalid ([`ArmModel::intersections`] of a model
/// built for `chain`). An invalid model or `q0` gives the error instead.
pub fn initial_intersections(
    robot: &Robot,
    chain: &Chain,
    q0: &[f64],
    obstacles: &[ObstacleSpec],
) -> Result<Vec<(String, String)>, SimError> {
    ArmModel::new(robot, chain)?.intersections(q0, obstacles)
}

/// The torque (N m; N for a prismatic joint) each chain joint's motor must exert to hold the
/// physics arm still at `q` under `gravity` (m/s^2), from the masses and centres of mass the
/// arm is built of (the URDF `<inertial>`s, fixed children folded in). The gradient of the
/// potential energy `V(q) = -sum_b m_b g . c_b(q)`: for joint i with axis `a_i` through `o_i`,
/// `tau_i = -a_i . sum_{b below i} (c_b - o_i) x m_b g`, or `-a_i . sum_{b below i} m_b g`
/// for a prismatic joint. An invalid model or `q` gives the error instead.
pub fn holding_torques(
    robot: &Robot,
    chain: &Chain,
    q: &[f64],
    gravity: [f64; 3],
) -> Result<Vec<f64>, SimError> {
    ArmModel::new(robot, chain)?.holding_torques(q, gravity)
}

/// A chain joint whose URDF effort limit is below what holding the arm against gravity needs
/// ([`holding_torques`]): the physics arm's motor saturates there and the arm sags away from
/// the command.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct EffortShortfall {
    /// The joint.
    pub joint: String,
    /// The holding torque's magnitude (N m; N for a prismatic joint).
    pub needed: f64,
    /// The URDF effort limit (same unit).
    pub limit: f64,
    /// The figures' unit ([`effort_unit`]).
    pub unit: &'static str,
}

/// The bound of a joint motor's effort: the URDF `effort`, none (`f64::MAX`) without a
/// `<limit>` or with `effort="0"`.
fn motor_max_force(limit: Option<Limit>) -> f64 {
    limit.map_or(
        f64::MAX,
        |l| if l.effort > 0.0 { l.effort } else { f64::MAX },
    )
}

/// The unit of a joint's effort: "N" for a prismatic joint, "N m" for a rotating one.
pub fn effort_unit(kind: JointKind) -> &'static str {
    match kind {
        JointKind::Prismatic => "N",
        _ => "N m",
    }
}

/// The chain joints that cannot hold the arm still at `q` under `gravity` within their URDF
/// effort limit (none is unlimited, as is `effort="0"`: the physics arm's motor then has no
/// bound), in chain order.
pub fn effort_shortfalls(
    robot: &Robot,
    chain: &Chain,
    q: &[f64],
    gravity: [f64; 3],
) -> Result<Vec<EffortShortfall>, SimError> {
    ArmModel::new(robot, chain)?.effort_shortfalls(q, gravity)
}

// ---------------------------------------------------------------------------------------------
// The world.

fn read_positions(mb: &rapier3d_f64::dynamics::Multibody, joints: &[JointSlot], out: &mut [f64]) {
    for (o, slot) in out.iter_mut().zip(joints) {
        *o = mb.link(slot.link_id).expect("link exists").joint.coords()[slot.axis as usize];
    }
}

const ARM_GROUP: Group = Group::GROUP_1;
const OBSTACLE_GROUP: Group = Group::GROUP_2;
/// Collider user data: obstacles carry this bit plus their index; arm colliders their link index.
const OBSTACLE_TAG: u128 = 1 << 64;

#[derive(Clone, Copy, Debug)]
struct JointSlot {
    /// Multibody link id.
    link_id: usize,
    axis: JointAxis,
    lower: f64,
    upper: f64,
    max_force: f64,
}

/// The physics arm among the obstacles.
pub struct PhysicsWorld {
    world: RapierWorld,
    cfg: PhysicsConfig,
    model: ArmModel,
    multibody: MultibodyIndex,
    body_handles: Vec<RigidBodyHandle>,
    joints: Vec<JointSlot>,
    /// Integrated command (position target of the position-plus-velocity motor).
    q_ref: Vec<f64>,
    /// Joint positions before and after the last step.
    q_prev: Vec<f64>,
    q_now: Vec<f64>,
    obstacles: Vec<ObstacleSpec>,
    obstacle_bodies: Vec<RigidBodyHandle>,
    obstacle_colliders: Vec<ColliderHandle>,
    steps: u64,
    /// Per (link, obstacle), row-major by link: touching after the last step, and engaged
    /// (touched and not yet apart by more than the release band).
    touching: Vec<bool>,
    /// Within the release band after the last step.
    near: Vec<bool>,
    engaged: Vec<bool>,
    events: usize,
    ticks_in_contact: usize,
    max_penetration: f64,
    /// (time, link index, obstacle index).
    first: Option<(f64, usize, usize)>,
    /// Body frames for [`PhysicsWorld::holding_torques_now`].
    poses: Vec<Isometry3<f64>>,
}

impl std::fmt::Debug for PhysicsWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhysicsWorld")
            .field("time", &self.time())
            .field("dof", &self.dof())
            .field("obstacles", &self.obstacles.len())
            .finish_non_exhaustive()
    }
}

/// The arm's rigid bodies at `q0` (the base fixed) and their collision shapes.
fn insert_arm(
    world: &mut RapierWorld,
    model: &ArmModel,
    q0: &[f64],
    arm_groups: InteractionGroups,
) -> Vec<RigidBodyHandle> {
    let mut poses = vec![Isometry3::identity(); model.bodies.len()];
    model.body_poses(q0, &mut poses);
    let mut body_handles = Vec::with_capacity(model.bodies.len());
    for (k, b) in model.bodies.iter().enumerate() {
        let builder = if k == 0 {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .additional_mass_properties(MassProperties::with_inertia_matrix(
                    na_vec(&b.com.coords),
                    b.mass,
                    na_mat(&b.inertia),
                ))
        };
        body_handles.push(world.insert_body(builder.pose(iso_to_pose(&poses[k]))));
    }
    for c in &model.collisions {
        let collider = ColliderBuilder::new(c.shape.clone())
            .position(c.origin)
            .density(0.0)
            .collision_groups(arm_groups)
            .active_collision_types(ActiveCollisionTypes::all())
            .user_data(c.link as u128);
        world.insert_collider(collider, Some(body_handles[model.links[c.link].1]));
    }

    for h in &body_handles {
        let colliders = &world.colliders;
        world.bodies[*h].recompute_mass_properties_from_colliders(colliders);
    }
    body_handles
}

/// The chain's joints as one multibody with force-based motors, displaced to `q0`.
fn insert_joints(
    world: &mut RapierWorld,
    model: &ArmModel,
    body_handles: &[RigidBodyHandle],
    q0: &[f64],
    cfg: &PhysicsConfig,
) -> Result<(Vec<JointSlot>, MultibodyIndex), SimError> {
    let mut joints = Vec::with_capacity(model.dof());
    for i in 0..model.dof() {
        let j = model.joint(i);
        let axis_frame = Pose::from_rotation(GenericJoint::complete_ang_frame(na_vec(&j.axis)));
        let (locked, axis) = match j.kind {
            JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
            _ => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
        };
        let (lower, upper) = j.bounds();
        let max_force = motor_max_force(j.limit);
        let mut data = GenericJoint::new(locked);
        data.set_local_frame1(iso_to_pose(&j.origin) * axis_frame)
            .set_local_frame2(axis_frame)
            .set_contacts_enabled(false)
            .set_motor_model(axis, MotorModel::ForceBased)
            .set_motor_max_force(axis, max_force);
        if lower.is_finite() && upper.is_finite() {
            data.set_limits(axis, [lower, upper]);
        }
        world
            .multibody_joints
            .insert(body_handles[j.parent_body], body_handles[i + 1], data, true)
            .ok_or_else(|| SimError::ArmModel {
                reason: format!("Rapier refused joint `{}` in the multibody", j.name),
            })?;
        let link_id = world
            .multibody_joints
            .rigid_body_link(body_handles[i + 1])
            .expect("inserted above")
            .id;
        joints.push(JointSlot {
            link_id,
            axis,
            lower,
            upper,
            max_force,
        });
    }
    let multibody = world
        .multibody_joints
        .rigid_body_link(body_handles[0])
        .map(|l| l.multibody)
        .ok_or_else(|| SimError::ArmModel {
            reason: "the chain has no moving joint".into(),
        })?;
    {
        let mb = world
            .multibody_joints
            .get_multibody_mut(multibody)
            .expect("multibody exists");
        mb.set_self_contacts_enabled(false);
        mb.damping_mut().fill(cfg.joint_damping);
        for (slot, &q) in joints.iter().zip(q0) {
            mb.link_mut(slot.link_id)
                .expect("link exists")
                .joint
                .apply_displacement(&[q]);
        }
        mb.forward_kinematics(&world.bodies, false);
        mb.update_rigid_bodies(&mut world.bodies, true);
    }
    Ok((joints, multibody))
}

/// The obstacles at their t = 0 poses: fixed bodies, or kinematic ones for moving obstacles.
fn insert_obstacles(
    world: &mut RapierWorld,
    obstacles: &[ObstacleSpec],
    obstacle_groups: InteractionGroups,
) -> (Vec<RigidBodyHandle>, Vec<ColliderHandle>) {
    let mut obstacle_bodies = Vec::with_capacity(obstacles.len());
    let mut obstacle_colliders = Vec::with_capacity(obstacles.len());
    for (i, o) in obstacles.iter().enumerate() {
        let builder = if o.is_moving() {
            RigidBodyBuilder::kinematic_position_based()
        } else {
            RigidBodyBuilder::fixed()
        };
        let h = world.insert_body(builder.pose(iso_to_pose(&o.pose_at(0.0))));
        let (shape, local) = o.shape.to_parry();
        let collider = ColliderBuilder::new(shape)
            .position(local)
            .collision_groups(obstacle_groups)
            .active_collision_types(ActiveCollisionTypes::all())
            .user_data(OBSTACLE_TAG | i as u128);
        obstacle_colliders.push(world.insert_collider(collider, Some(h)));
        obstacle_bodies.push(h);
    }
    (obstacle_bodies, obstacle_colliders)
}

impl PhysicsWorld {
    /// Builds the world at t = 0 with the arm at `q0` (at rest) and the obstacles at their
    /// t = 0 poses. The obstacles are expected to have passed `ObstacleSpec::validate`.
    pub fn new(
        robot: &Robot,
        chain: &Chain,
        q0: &[f64],
        obstacles: &[ObstacleSpec],
        cfg: &PhysicsConfig,
    ) -> Result<Self, SimError> {
        cfg.validate()?;
        Self::with_model(&ArmModel::new(robot, chain)?, q0, obstacles, cfg)
    }

    /// [`PhysicsWorld::new`] with the arm of `model` (a clone: its shapes are shared).
    pub fn with_model(
        model: &ArmModel,
        q0: &[f64],
        obstacles: &[ObstacleSpec],
        cfg: &PhysicsConfig,
    ) -> Result<Self, SimError> {
        cfg.validate()?;
        let model = model.clone();
        check_q(&model, q0)?;
        for o in obstacles {
            o.validate().map_err(|reason| SimError::InvalidObstacle {
                name: o.name.clone(),
                reason,
            })?;
        }

        let mut world = RapierWorld::new();
        world.gravity = Vector::new(cfg.gravity[0], cfg.gravity[1], cfg.gravity[2]);
        world.integration_parameters.dt = cfg.dt;
        world.integration_parameters.num_solver_iterations = cfg.solver_iterations;
        // Recycled contacts keep the distances of their last full update (measured: a stale
        // 8.7 mm while the obstacle moved 5 cm into the link): contact counting needs fresh ones.
        world.integration_parameters.contact_recycling = false;
        // No CCD: its post-solve check of every body's motion is all it would do here. It acts
        // on a body moving farther in one step than its CCD thickness (the LWR4's links: the
        // radii of their cylinders, 6 to 7 cm), 60 m/s at 1 kHz, where the arm's fastest point
        // moves at a few m/s.
        world.integration_parameters.max_ccd_substeps = 0;
        // Rapier's step statistics (constraint and contact counts, which walk the contact graph
        // every step) are read by nothing here.
        world.physics_pipeline.counters.disable();

        let arm_groups =
            InteractionGroups::new(ARM_GROUP, OBSTACLE_GROUP, InteractionTestMode::And);
        let obstacle_groups =
            InteractionGroups::new(OBSTACLE_GROUP, ARM_GROUP, InteractionTestMode::And);

        let body_handles = insert_arm(&mut world, &model, q0, arm_groups);

        let (joints, multibody) = insert_joints(&mut world, &model, &body_handles, q0, cfg)?;

        let (obstacle_bodies, obstacle_colliders) =
            insert_obstacles(&mut world, obstacles, obstacle_groups);

        let pairs = model.links.len() * obstacles.len();
        Ok(PhysicsWorld {
            world,
            cfg: cfg.clone(),
            multibody,
            body_handles,
            joints,
            q_ref: q0.to_vec(),
            q_prev: q0.to_vec(),
            q_now: q0.to_vec(),
            obstacles: obstacles.to_vec(),
            obstacle_bodies,
            obstacle_colliders,
            steps: 0,
            touching: vec![false; pairs],
            near: vec![false; pairs],
            engaged: vec![false; pairs],
            events: 0,
            ticks_in_contact: 0,
            max_penetration: 0.0,
            first: None,
            poses: vec![Isometry3::identity(); model.bodies.len()],
            model,
        })
    }

    /// Number of joints (chain order).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The settings the world was built with.
    pub fn config(&self) -> &PhysicsConfig {
        &self.cfg
    }

    /// Simulated time (s): steps taken times dt.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.cfg.dt
    }

    /// One physics step of dt: motors toward `qdot_cmd` (chain order), kinematic obstacles
    /// moved to their poses at the new time, contacts counted.
    ///
    /// Panics if `qdot_cmd.len() != self.dof()`.
    pub fn step(&mut self, qdot_cmd: &[f64]) {
        assert_eq!(qdot_cmd.len(), self.joints.len(), "one rate per joint");
        let dt = self.cfg.dt;
        let mb = self
            .world
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("multibody exists");
        for (i, slot) in self.joints.iter().enumerate() {
            // Rapier clamps the target rate at the limits; a NaN command becomes a stop.
            let v = if qdot_cmd[i].is_finite() {
                qdot_cmd[i]
            } else {
                0.0
            };
            let data = &mut mb.link_mut(slot.link_id).expect("link exists").joint.data;
            match self.cfg.motor {
                MotorMode::Velocity { damping } => {
                    data.set_motor_velocity(slot.axis, v, damping);
                }
                MotorMode::PositionVelocity { stiffness, damping } => {
                    // q(t + dt) = q_ref(t) + v dt when the motor is stiff: the target is the
                    // integrated command at the start of the step.
                    data.set_motor(slot.axis, self.q_ref[i], v, stiffness, damping);
                }
            }
            self.q_ref[i] = (self.q_ref[i] + v * dt).clamp(slot.lower, slot.upper);
        }
        let t_next = (self.steps + 1) as f64 * dt;
        for (o, h) in self.obstacles.iter().zip(&self.obstacle_bodies) {
            if o.is_moving() {
                self.world.bodies[*h].set_next_kinematic_position(iso_to_pose(&o.pose_at(t_next)));
            }
        }
        self.world.step();
        self.steps += 1;
        std::mem::swap(&mut self.q_prev, &mut self.q_now);
        let mb = self
            .world
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("multibody exists");
        read_positions(mb, &self.joints, &mut self.q_now);
        self.count_contacts();
    }

    /// Reads the narrow phase. Contacts are those Rapier computed for this step, i.e. at the
    /// poses at the start of the step (one step of lag).
    fn count_contacts(&mut self) {
        self.touching.fill(false);
        self.near.fill(false);
        let n_obs = self.obstacles.len();
        let release = self.cfg.contact_tolerance + self.cfg.contact_release;
        let mut any = false;
        for (oi, &oc) in self.obstacle_colliders.iter().enumerate() {
            for pair in self.world.narrow_phase.contact_pairs_with(oc) {
                let other = if pair.collider1 == oc {
                    pair.collider2
                } else {
                    pair.collider1
                };
                let Some(c) = self.world.colliders.get(other) else {
                    continue;
                };
                if c.user_data & OBSTACLE_TAG != 0 {
                    continue;
                }
                let link = c.user_data as usize;
                let k = link * n_obs + oi;
                let Some((_, deepest)) = pair.find_deepest_contact() else {
                    continue;
                };
                if deepest.dist <= self.cfg.contact_tolerance {
                    any = true;
                    self.touching[k] = true;
                    self.max_penetration = self.max_penetration.max(-deepest.dist);
                    if !self.engaged[k] {
                        self.events += 1;
                        if self.first.is_none() {
                            self.first = Some((self.time(), link, oi));
                        }
                    }
                    self.engaged[k] = true;
                }
                if deepest.dist <= release {
                    self.near[k] = true;
                }
            }
        }
        // Pairs Rapier no longer reports (beyond its prediction distance) are apart too.
        for (e, n) in self.engaged.iter_mut().zip(&self.near) {
            *e &= *n;
        }
        if any {
            self.ticks_in_contact += 1;
        }
    }

    /// Joint positions from the multibody coordinates, chain order. Panics if
    /// `out.len() != self.dof()`.
    pub fn joint_positions(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.q_now);
    }

    /// Joint rates over the last step, (q(t) - q(t - dt)) / dt, from the multibody coordinates
    /// (zero before the first step), chain order. These are the rates the positions were
    /// integrated with; see `solver_joint_velocities` for Rapier's own.
    pub fn joint_velocities(&self, out: &mut [f64]) {
        assert_eq!(out.len(), self.joints.len());
        for ((o, a), b) in out.iter_mut().zip(&self.q_now).zip(&self.q_prev) {
            *o = (a - b) / self.cfg.dt;
        }
    }

    /// Rapier's generalized joint velocities after the last step, chain order. With the
    /// position-plus-velocity motor they differ from the rate the positions moved at by the
    /// motor's position-correction term (measured: 0.454 against 0.471 rad/s at a 1.8e-4 rad
    /// position error).
    pub fn solver_joint_velocities(&self, out: &mut [f64]) {
        assert_eq!(out.len(), self.joints.len());
        let mb = self.multibody();
        for (o, slot) in out.iter_mut().zip(&self.joints) {
            *o = mb.joint_velocity(mb.link(slot.link_id).expect("link exists"))[0];
        }
    }

    /// The position target of the position-plus-velocity motor: q0 + sum of qdot_cmd dt,
    /// clamped to the joint limits.
    pub fn integrated_command(&self) -> &[f64] {
        &self.q_ref
    }

    /// [`holding_torques`] at the arm's joint positions now, into `out` (chain order). Allocates
    /// nothing.
    pub fn holding_torques_now(&mut self, out: &mut [f64]) {
        assert_eq!(out.len(), self.joints.len());
        self.model.body_poses(&self.q_now, &mut self.poses);
        let g = Vector3::from(self.cfg.gravity);
        self.model.holding_torques_into(&self.poses, &g, out);
    }

    /// The effort limit of each joint's motor (N m or N; `f64::MAX` when the URDF has none).
    pub fn effort_limits(&self, out: &mut [f64]) {
        assert_eq!(out.len(), self.joints.len());
        for (o, s) in out.iter_mut().zip(&self.joints) {
            *o = s.max_force;
        }
    }

    fn multibody(&self) -> &rapier3d_f64::dynamics::Multibody {
        self.world
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("multibody exists")
    }

    /// The contact record so far; allocates only the two names of a first contact.
    pub fn contacts(&self) -> ContactStats {
        ContactStats {
            events: self.events,
            ticks_in_contact: self.ticks_in_contact,
            touching_now: self.touching.iter().any(|&t| t),
            max_penetration: self.max_penetration,
            first: self.first.map(|(t, l, o)| {
                (
                    t,
                    self.model.links[l].0.clone(),
                    self.obstacles[o].name.clone(),
                )
            }),
        }
    }

    /// Names of the simulated URDF links (base first); indices for `link_pose`.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.model.links.iter().map(|(n, _, _)| n.as_str())
    }

    /// World pose of simulated link `i` (see `link_names`), from the Rapier bodies.
    pub fn link_pose(&self, i: usize) -> Isometry3<f64> {
        let (_, body, local) = &self.model.links[i];
        pose_to_iso(self.world.bodies[self.body_handles[*body]].position()) * local
    }

    /// World pose of the link named `name`, if simulated.
    pub fn link_pose_by_name(&self, name: &str) -> Option<Isometry3<f64>> {
        let i = self.model.links.iter().position(|(n, _, _)| n == name)?;
        Some(self.link_pose(i))
    }

    /// Pose of obstacle `i` in the Rapier world.
    pub fn obstacle_pose(&self, i: usize) -> Isometry3<f64> {
        pose_to_iso(self.world.bodies[self.obstacle_bodies[i]].position())
    }

    /// Total mass of the simulated arm's moving bodies as Rapier sees it (kg).
    pub fn arm_mass(&self) -> f64 {
        self.body_handles[1..]
            .iter()
            .map(|h| self.world.bodies[*h].mass())
            .sum()
    }

    /// Centre of mass of the whole moving arm, world frame, from the Rapier bodies.
    pub fn arm_center_of_mass(&self) -> Point3<f64> {
        let mut acc = Vector3::zeros();
        let mut m = 0.0;
        for h in &self.body_handles[1..] {
            let b = &self.world.bodies[*h];
            let c = b.center_of_mass();
            acc += Vector3::new(c.x, c.y, c.z) * b.mass();
            m += b.mass();
        }
        Point3::from(acc / m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics::{PackageDirs, load_meshes, load_urdf};
    use std::path::Path;

    /// Every collision mesh of the shipped robots: the shape used for it (the collider and the
    /// distance queries' shape: its hull, or a decomposition where the hull is too coarse)
    /// holds every vertex of the mesh, and its volume (a compound's: the sum of its parts,
    /// which may overlap) exceeds the mesh's by at most the excess docs/robots.md states. The
    /// mesh volume is the divergence theorem's; the hull's, parry's. Prints the table:
    /// `cargo test -p tpm-sim --lib collision_shapes -- --nocapture`.
    #[test]
    fn collision_shapes_hold_their_meshes_and_decompose_the_coarse_hulls() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots");
        let robots = [
            root.join("panda_description/urdf/panda.urdf"),
            root.join("ur_description/urdf/ur5_robot.urdf"),
        ];
        let (mut worst, mut count, mut decomposed) = (0.0_f64, 0, Vec::new());
        for urdf in &robots {
            let mut robot = load_urdf(urdf).unwrap();
            load_meshes(&mut robot, urdf, &PackageDirs::new(vec![root.clone()])).unwrap();
            for link in &robot.links {
                for g in &link.collisions {
                    let Some(mesh) = &g.mesh else { continue };
                    let points: Vec<Vector> = mesh
                        .vertices
                        .iter()
                        .map(|v| Vector::new(v.x, v.y, v.z))
                        .collect();
                    let hull = SharedShape::convex_hull(&points).unwrap();
                    let (shape, _, query) = collision_shape(g).unwrap();
                    assert_eq!(
                        query.mass_properties(1.0).mass(),
                        hull.mass_properties(1.0).mass(),
                        "{}: the distance queries use the hull",
                        link.name
                    );
                    let volume = enclosed_volume(mesh);
                    let hull_excess = hull.mass_properties(1.0).mass() / volume - 1.0;
                    let excess = shape.mass_properties(1.0).mass() / volume - 1.0;
                    let parts = shape.as_compound().map_or(1, |c| c.shapes().len());
                    println!(
                        "{:>16} mesh {:>7.1} cm3, hull {:>+6.1}%, used {:>2} part(s) {:>+6.1}%",
                        link.name,
                        volume * 1e6,
                        100.0 * hull_excess,
                        parts,
                        100.0 * excess
                    );
                    let outside = points
                        .iter()
                        .map(|p| shape.distance_to_point(&Pose::IDENTITY, *p, true))
                        .fold(0.0_f64, f64::max);
                    assert!(
                        outside < 1e-9,
                        "{}: a vertex {outside} m outside",
                        link.name
                    );
                    // The hull may drop a vertex within rounding of a face: 1e-4 of the volume.
                    assert!(excess > -1e-4, "{}: shape smaller than its mesh", link.name);
                    if parts > 1 {
                        decomposed.push(link.name.clone());
                        assert!(hull_excess > COARSE_HULL - 1.0, "{}", link.name);
                    }
                    worst = worst.max(excess);
                    count += 1;
                }
            }
        }
        assert_eq!(count, 16, "collision meshes");
        assert_eq!(decomposed, ["upper_arm_link", "forearm_link"]);
        assert!(worst < 0.25, "largest excess {:.1}%", 100.0 * worst);
    }

    /// The UR5 as shipped (mesh collision geometry, two links decomposed) and its chain.
    fn ur5() -> (Robot, Chain) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots");
        let urdf = root.join("ur_description/urdf/ur5_robot.urdf");
        let mut robot = load_urdf(&urdf).unwrap();
        load_meshes(&mut robot, &urdf, &PackageDirs::new(vec![root])).unwrap();
        let chain = Chain::from_robot(&robot, "world", "tool0").unwrap();
        (robot, chain)
    }

    /// What a run builds of one model (the link shapes of the distance queries, the physics
    /// world's colliders) holds the model's shapes themselves, not shapes built again: the
    /// costly part of a mesh arm's start-up (the convex decompositions) is done once a run.
    #[test]
    fn the_geometry_and_the_physics_world_share_the_models_shapes() {
        let (robot, chain) = ur5();
        let model = ArmModel::new(&robot, &chain).unwrap();
        let same = |a: &SharedShape, b: &SharedShape| std::sync::Arc::ptr_eq(&a.0, &b.0);
        let in_model = |shape: &SharedShape, query: bool| {
            model
                .collisions
                .iter()
                .any(|c| same(shape, if query { &c.query } else { &c.shape }))
        };
        let arm = ArmGeometry::of(&model, &chain).unwrap();
        let mut single = 0;
        for link in arm.links.iter().flatten() {
            // A link of one shape at the body's origin uses the model's query shape as is.
            if link.shape.as_compound().is_none() {
                assert!(in_model(&link.shape, true), "a link's shape was rebuilt");
                single += 1;
            }
        }
        assert!(single >= 4, "{single} single-shape links");
        let world =
            PhysicsWorld::with_model(&model, &[0.0; 6], &[], &PhysicsConfig::default()).unwrap();
        let colliders: Vec<_> = world
            .world
            .colliders
            .iter()
            .map(|(_, c)| c.shared_shape().clone())
            .collect();
        assert_eq!(colliders.len(), model.collisions.len());
        let decomposed = model
            .collisions
            .iter()
            .filter(|c| c.shape.as_compound().is_some())
            .count();
        assert_eq!(decomposed, 2, "the UR5's decomposed links");
        for c in &colliders {
            assert!(in_model(c, false), "a collider's shape was rebuilt");
        }
    }

    /// A model serves only the chain it was built for: another chain's frames would index the
    /// wrong bodies.
    #[test]
    fn an_arm_model_is_refused_for_another_chain() {
        let (robot, chain) = ur5();
        let model = ArmModel::new(&robot, &chain).unwrap();
        let shorter = Chain::from_robot(&robot, "world", "wrist_3_link").unwrap();
        assert!(ArmGeometry::of(&model, &shorter).is_ok(), "the same joints");
        let other = Chain::from_robot(&robot, "base_link", "wrist_2_link").unwrap();
        let err = ArmGeometry::of(&model, &other).unwrap_err().to_string();
        assert!(err.contains("built for the chain"), "{err}");
    }
}
