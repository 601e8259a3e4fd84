//! Obstacles as scene data (`ObstacleSpec`, read from the scene file) and as parry shapes at
//! their current poses (`ObstacleSet`, the controller's `ObstacleField`). No Rapier here: the
//! `--physics none` mode measures distances with the same set.
//!
//! Capsules and cylinders have their axis along the obstacle's local z axis (as URDF shapes);
//! `half_height` is half the length of the cylindrical part.

use crate::physics::{ArmGeometry, LinkShape};
use control::de::exact;
use control::{LinkProximity, ObstacleField, Proximity};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::{Aabb, BoundingSphere, BoundingVolume};
use parry3d_f64::math::{Pose, Real, Rotation, Vector};
use parry3d_f64::partitioning::BvhNode;
use parry3d_f64::query::details::contact_convex_polyhedron_ball;
use parry3d_f64::query::{Contact, DefaultQueryDispatcher, PointQuery, QueryDispatcher};
use parry3d_f64::shape::{Ball, Cylinder, HalfSpace, SharedShape};
use serde::Deserialize;

/// One obstacle of a scene: a shape at a pose, fixed or moving.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Its name, unique in the scene.
    pub name: String,
    /// Its geometry.
    pub shape: ObstacleShape,
    /// Position of the shape's centre at t = 0, world frame (m).
    #[serde(deserialize_with = "exact")]
    pub position: [f64; 3],
    /// Orientation as URDF roll-pitch-yaw (rad): R = Rz(yaw) Ry(pitch) Rx(roll).
    #[serde(default, deserialize_with = "exact")]
    pub rpy: [f64; 3],
    /// Absent: the obstacle is fixed.
    #[serde(default)]
    pub motion: Option<Motion>,
}

pub use control::ObstacleShape;

/// A translation added to the base pose, world frame; the orientation never changes.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    /// offset(t) = velocity t.
    Linear {
        /// World frame (m/s).
        #[serde(deserialize_with = "exact")]
        velocity: [f64; 3],
    },
    /// offset(t) = amplitude sin(2 pi t / period).
    Sine {
        /// World frame (m).
        #[serde(deserialize_with = "exact")]
        amplitude: [f64; 3],
        /// Period (s).
        period: f64,
    },
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn positive(what: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(format!("{what} must be a positive finite number, got {x}"))
    }
}

impl Motion {
    /// The translation offset at time `t`, world frame.
    pub fn offset(&self, t: f64) -> Vector3<f64> {
        match self {
            Motion::Linear { velocity } => Vector3::from(*velocity) * t,
            Motion::Sine { amplitude, period } => {
                Vector3::from(*amplitude) * (std::f64::consts::TAU * t / period).sin()
            }
        }
    }
}

/// Parry's view of an obstacle shape.
pub trait ToParry {
    /// The parry shape and its pose in the obstacle frame (parry cylinders are along y; ours
    /// along z).
    fn to_parry(&self) -> (SharedShape, Pose);
}

impl ToParry for ObstacleShape {
    fn to_parry(&self) -> (SharedShape, Pose) {
        match *self {
            ObstacleShape::Ball { radius } => (SharedShape::ball(radius), Pose::IDENTITY),
            ObstacleShape::Cuboid {
                half_extents: [x, y, z],
            } => (SharedShape::cuboid(x, y, z), Pose::IDENTITY),
            ObstacleShape::Capsule {
                radius,
                half_height,
            } => (SharedShape::capsule_z(half_height, radius), Pose::IDENTITY),
            ObstacleShape::Cylinder {
                radius,
                half_height,
            } => (SharedShape::cylinder(half_height, radius), y_to_z()),
        }
    }
}

/// The rotation taking a y-aligned parry shape to a z-aligned one: Rx(pi/2).
pub(crate) fn y_to_z() -> Pose {
    Pose::from_rotation(Rotation::from_axis_angle(
        Vector::X,
        std::f64::consts::FRAC_PI_2,
    ))
}

impl ObstacleSpec {
    /// A fixed obstacle, unrotated, centred at `position` (world frame, m).
    pub fn fixed(name: &str, shape: ObstacleShape, position: [f64; 3]) -> Self {
        Self {
            name: name.into(),
            shape,
            position,
            rpy: [0.0; 3],
            motion: None,
        }
    }

    /// Checks what serde cannot: a name, positive finite sizes, finite numbers everywhere.
    pub fn validate(&self) -> Result<(), String> {
        let ctx = |e: String| format!("obstacle `{}`: {e}", self.name);
        if self.name.trim().is_empty() {
            return Err("an obstacle needs a non-empty name".into());
        }
        match self.shape {
            // A ball of radius 0 is a point obstacle (distance to the point), as papers state them.
            ObstacleShape::Ball { radius: 0.0 } => {}
            ObstacleShape::Ball { radius } => positive("radius", radius).map_err(ctx)?,
            ObstacleShape::Cuboid { half_extents } => {
                for (axis, h) in ["x", "y", "z"].iter().zip(half_extents) {
                    positive(&format!("half_extents.{axis}"), h).map_err(ctx)?;
                }
            }
            ObstacleShape::Capsule {
                radius,
                half_height,
            }
            | ObstacleShape::Cylinder {
                radius,
                half_height,
            } => {
                positive("radius", radius).map_err(ctx)?;
                positive("half_height", half_height).map_err(ctx)?;
            }
        }
        if !finite3(&self.position) {
            return Err(ctx(format!(
                "position must be finite, got {:?}",
                self.position
            )));
        }
        if !finite3(&self.rpy) {
            return Err(ctx(format!("rpy must be finite, got {:?}", self.rpy)));
        }
        match &self.motion {
            None => {}
            Some(Motion::Linear { velocity }) if !finite3(velocity) => {
                return Err(ctx(format!("velocity must be finite, got {velocity:?}")));
            }
            Some(Motion::Linear { .. }) => {}
            Some(Motion::Sine { amplitude, period }) => {
                if !finite3(amplitude) {
                    return Err(ctx(format!("amplitude must be finite, got {amplitude:?}")));
                }
                positive("period", *period).map_err(ctx)?;
            }
        }
        Ok(())
    }

    /// The pose at t = 0 (position and roll-pitch-yaw).
    pub fn base_pose(&self) -> Isometry3<f64> {
        let [r, p, y] = self.rpy;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.position)),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }

    /// Pose at time `t`: the base pose translated by the motion's offset (world frame).
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let mut pose = self.base_pose();
        if let Some(m) = &self.motion {
            pose.translation.vector += m.offset(t);
        }
        pose
    }

    /// True when the obstacle moves.
    pub fn is_moving(&self) -> bool {
        self.motion.is_some()
    }
}

/// Validates every spec and checks that names are unique.
pub fn validate_obstacles(specs: &[ObstacleSpec]) -> Result<(), String> {
    for (i, s) in specs.iter().enumerate() {
        s.validate()?;
        if specs[..i].iter().any(|o| o.name == s.name) {
            return Err(format!("two obstacles are named `{}`", s.name));
        }
    }
    Ok(())
}

pub(crate) fn iso_to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

pub(crate) fn pose_to_iso(pose: &Pose) -> Isometry3<f64> {
    let (q, t) = (pose.rotation, pose.translation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

pub(crate) fn point_to_vec(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

pub(crate) fn vec_to_point(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// The obstacles of a scene as parry shapes at their poses for the current time.
#[derive(Clone)]
pub struct ObstacleSet {
    specs: Vec<ObstacleSpec>,
    shapes: Vec<SharedShape>,
    /// Shape pose in the obstacle frame (non-identity for cylinders).
    shape_local: Vec<Pose>,
    /// Obstacle frame in the world, at the current time.
    poses: Vec<Isometry3<f64>>,
    /// Shape pose in the world: `poses[i] * shape_local[i]`, in parry's types.
    shape_world: Vec<Pose>,
    /// Each shape's bounding sphere in the world.
    sphere_world: Vec<BoundingSphere>,
    /// Each obstacle's ball, when its shape is one (the queries' direct path).
    balls: Vec<Option<Ball>>,
    time: f64,
    /// The arm's link shapes, for [`ObstacleField::closest_to_link`].
    arm: ArmGeometry,
    /// The same shapes taken apart for [`ObstacleSet::link_contact`], by chain frame index.
    link_parts: Vec<Option<LinkParts>>,
}

/// A link's collision shape as parry's shape-shape `contact` sees it: the parts of its
/// compound in the order the compound's BVH visits them, or the one shape itself.
#[derive(Clone)]
struct LinkParts {
    /// Whether the link's shape is a compound (its parts then have their own poses and AABBs).
    compound: bool,
    /// Whether every part is `convex_vs_ball` (a ball obstacle then takes [`ObstacleSet::ball_contact`]).
    convex_vs_ball: bool,
    parts: Vec<LinkPart>,
}

#[derive(Clone)]
struct LinkPart {
    /// The part's pose in the link frame (identity when the link is not a compound).
    pose: Pose,
    /// `pose.rotation.inverse()` (a conjugate: exact), as `Pose::inv_mul` computes it.
    inv_rotation: Rotation,
    shape: SharedShape,
    /// The shape when it is a cylinder, for a direct call of its point projection (the one
    /// `shape`'s dynamic dispatch reaches).
    cylinder: Option<Cylinder>,
    /// The compound's BVH leaf of this part: its AABB in the link frame.
    aabb: Aabb,
    /// parry's dispatcher sends this part against a ball to `contact_convex_polyhedron_ball`:
    /// it is convex and neither a ball nor a half-space.
    convex_vs_ball: bool,
}

impl LinkParts {
    fn new(shape: &SharedShape) -> Self {
        let part = |pose: Pose, shape: &SharedShape, aabb: Aabb| LinkPart {
            pose,
            inv_rotation: pose.rotation.inverse(),
            cylinder: shape.as_cylinder().copied(),
            convex_vs_ball: shape.as_ball().is_none()
                && shape.as_shape::<HalfSpace>().is_none()
                && shape.is_convex(),
            shape: shape.clone(),
            aabb,
        };
        let (compound, parts) = match shape.as_compound() {
            // A leaf whose AABB meets the query's is inside every ancestor's (their AABBs are
            // the leaves' exact min/max), so a pruned traversal visits a subsequence of the
            // full one: this order.
            Some(c) => (
                true,
                c.bvh()
                    .leaves(|_: &BvhNode| true)
                    .map(|i| {
                        let (pose, s) = &c.shapes()[i as usize];
                        part(*pose, s, c.aabbs()[i as usize])
                    })
                    .collect::<Vec<_>>(),
            ),
            None => (
                false,
                vec![part(Pose::IDENTITY, shape, Aabb::new_invalid())],
            ),
        };
        LinkParts {
            compound,
            convex_vs_ball: parts.iter().all(|p| p.convex_vs_ball),
            parts,
        }
    }
}

impl std::fmt::Debug for ObstacleSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObstacleSet")
            .field("specs", &self.specs)
            .field("time", &self.time)
            .finish_non_exhaustive()
    }
}

impl ObstacleSet {
    /// Builds the set at t = 0. The specs are expected to have passed `validate`.
    pub fn new(specs: &[ObstacleSpec]) -> Self {
        let (shapes, shape_local): (Vec<SharedShape>, _) =
            specs.iter().map(|s| s.shape.to_parry()).unzip();
        let mut set = ObstacleSet {
            specs: specs.to_vec(),
            balls: shapes.iter().map(|s| s.as_ball().copied()).collect(),
            shapes,
            shape_local,
            poses: vec![Isometry3::identity(); specs.len()],
            shape_world: vec![Pose::IDENTITY; specs.len()],
            sphere_world: vec![BoundingSphere::new(Vector::ZERO, 0.0); specs.len()],
            time: f64::NAN,
            arm: ArmGeometry::default(),
            link_parts: Vec::new(),
        };
        set.set_time(0.0);
        set
    }

    /// Moves every obstacle to its pose at time `t`. Allocation-free.
    pub fn set_time(&mut self, t: f64) {
        self.time = t;
        for i in 0..self.specs.len() {
            let pose = self.specs[i].pose_at(t);
            self.shape_world[i] = iso_to_pose(&pose) * self.shape_local[i];
            self.sphere_world[i] = self.shapes[i].compute_bounding_sphere(&self.shape_world[i]);
            self.poses[i] = pose;
        }
    }

    /// The same set, answering link-geometry queries for `arm`.
    pub fn with_arm(mut self, arm: ArmGeometry) -> Self {
        self.link_parts = arm
            .links
            .iter()
            .map(|l| l.as_ref().map(|l| LinkParts::new(&l.shape)))
            .collect();
        self.arm = arm;
        self
    }

    /// The time of the current poses.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Pose of obstacle `i` (its frame, centred on the shape), world frame.
    pub fn pose(&self, i: usize) -> Isometry3<f64> {
        self.poses[i]
    }

    /// The obstacles as the scene gives them.
    pub fn specs(&self) -> &[ObstacleSpec] {
        &self.specs
    }
}

impl ObstacleField for ObstacleSet {
    fn len(&self) -> usize {
        self.specs.len()
    }

    /// parry's `project_point` with `solid = false`: the nearest point of the boundary, also
    /// from inside; distance = |p - point|, negated when p is inside.
    fn closest(&self, index: usize, p: &Point3<f64>) -> Proximity {
        let q = point_to_vec(p);
        let proj = self.shapes[index].project_point(&self.shape_world[index], q, false);
        let d = (q - proj.point).length();
        Proximity {
            point: vec_to_point(proj.point),
            distance: if proj.is_inside { -d } else { d },
        }
    }

    fn name(&self, index: usize) -> &str {
        &self.specs[index].name
    }

    /// A ball's (or point's) signed distance along the segment is smallest where the segment
    /// comes nearest its centre ([`control::tasks::segment_parameter_of_point`]). Other shapes
    /// are searched.
    fn segment_parameter(&self, index: usize, a: &Point3<f64>, b: &Point3<f64>) -> Option<f64> {
        self.balls[index]?;
        let c = vec_to_point(self.shape_world[index].translation);
        Some(control::tasks::segment_parameter_of_point(a, b, &c))
    }

    /// A bounding-sphere test first (no query when the spheres are `max_distance` apart), then
    /// parry's shape-shape `contact` with `max_distance` as its prediction: the closest points
    /// when apart, the deepest points and minus the depth when intersecting.
    fn closest_to_link(
        &self,
        frame: usize,
        frame_pose: &Isometry3<f64>,
        index: usize,
        max_distance: f64,
    ) -> Option<LinkProximity> {
        let link = self.arm.links.get(frame)?.as_ref()?;
        let pose = iso_to_pose(frame_pose);
        let centre = pose.transform_point(link.center);
        if self.apart(link, centre, index) >= max_distance {
            return None;
        }
        self.link_contact(frame, &pose, index, max_distance)
    }

    /// As the default, with the same result, but the obstacle whose bounding sphere is nearest
    /// the link's asked first: the others are then mostly skipped by the sphere test.
    fn nearest_to_link(
        &self,
        frame: usize,
        frame_pose: &Isometry3<f64>,
    ) -> Option<(usize, LinkProximity)> {
        let link = self.arm.links.get(frame)?.as_ref()?;
        let pose = iso_to_pose(frame_pose);
        let centre = pose.transform_point(link.center);
        // The first obstacles' sphere gaps, kept for the second pass (the same values).
        let mut gaps = [0.0; 8];
        let first = (0..self.len())
            .map(|i| {
                let apart = self.apart(link, centre, i);
                if let Some(g) = gaps.get_mut(i) {
                    *g = apart;
                }
                (i, apart)
            })
            .reduce(|a, b| if b.1 < a.1 { b } else { a })?
            .0;
        let mut best = self
            .link_contact(frame, &pose, first, f64::INFINITY)
            .map(|lp| (first, lp));
        for i in (0..self.len()).filter(|&i| i != first) {
            let (at, bound) = best.map_or((usize::MAX, f64::INFINITY), |b| (b.0, b.1.distance));
            // A lower index wins a tie, as in index order.
            let apart = match gaps.get(i) {
                Some(&g) => g,
                None => self.apart(link, centre, i),
            };
            if apart > bound || (i > at && apart >= bound) {
                continue;
            }
            if let Some(lp) = self.link_contact(frame, &pose, i, bound)
                && (lp.distance < bound || (i < at && lp.distance == bound))
            {
                best = Some((i, lp));
            }
        }
        best
    }

    fn has_link_geometry(&self, frame: usize) -> bool {
        self.arm.links.get(frame).is_some_and(Option::is_some)
    }
}

impl ObstacleSet {
    /// A lower bound on the distance between `link` (its bounding sphere centred at `centre`,
    /// world frame) and obstacle `index`: the gap between their bounding spheres.
    fn apart(&self, link: &LinkShape, centre: Vector, index: usize) -> f64 {
        let sphere = &self.sphere_world[index];
        (centre - sphere.center).length() - link.radius - sphere.radius
    }

    /// parry's shape-shape `contact` between `link` at `pose` and obstacle `index`, with
    /// `max_distance` in `[0, FAR]` as its prediction (parry's compound query panics on a
    /// negative one, which a bound from an intersecting obstacle is): the closest points when
    /// apart, the deepest points and minus the depth when intersecting.
    ///
    /// The same operations as `parry3d_f64::query::contact` in the same order, so the same
    /// bits, without its dynamic dispatch and compound traversal: a compound link's parts are
    /// asked in its BVH's order, each whose AABB meets the obstacle's loosened one; a part
    /// against a ball goes straight to the ball query the dispatcher would pick; only the
    /// points are carried back to the world.
    fn link_contact(
        &self,
        frame: usize,
        pose: &Pose,
        index: usize,
        max_distance: f64,
    ) -> Option<LinkProximity> {
        let link = self.link_parts[frame].as_ref()?;
        let prediction = max_distance.clamp(0.0, FAR);
        let pos2 = &self.shape_world[index];
        if let Some(ball) = &self.balls[index]
            && link.convex_vs_ball
        {
            return Self::ball_contact(link, pose, pos2, ball, prediction);
        }
        let pos12 = pose.inv_mul(pos2);
        let c = if link.compound {
            let aabb2 = self.shapes[index].compute_aabb(&pos12).loosened(prediction);
            let mut best: Option<Contact> = None;
            for part in &link.parts {
                if !part.aabb.intersects(&aabb2) {
                    continue;
                }
                let pos = part.pose.inv_mul(&pos12);
                if let Some(mut c) = self.part_contact(part, &pos, index, prediction)
                    && best.is_none_or(|b| c.dist < b.dist)
                {
                    c.point1 = part.pose * c.point1;
                    best = Some(c);
                }
            }
            best
        } else {
            self.part_contact(&link.parts[0], &pos12, index, prediction)
        }?;
        Some(LinkProximity {
            on_link: vec_to_point(*pose * c.point1),
            on_obstacle: vec_to_point(*pos2 * c.point2),
            distance: c.dist,
        })
    }

    /// `link_contact` against a ball when every part of the link is `convex_vs_ball`: the
    /// same operations on the same values, so the same bits, but a part's query stops at its
    /// distance, its projected point and the normal there (`contact_convex_polyhedron_ball`'s
    /// first half, [`ball_hit`]), the ball's centre carried into the part's frame alone
    /// (`Pose::inv_mul`'s translation). The rotations the contact's second point needs
    /// (`pos12`'s and the part's), and the points' ways back to the world, are computed once,
    /// for the part that wins.
    fn ball_contact(
        link: &LinkParts,
        pose: &Pose,
        pos2: &Pose,
        ball: &Ball,
        prediction: Real,
    ) -> Option<LinkProximity> {
        let inv_rot1 = pose.rotation.inverse();
        // pos12.translation: the ball's centre in the link frame.
        let center12 = inv_rot1 * (pos2.translation - pose.translation);
        let (k, hit) = if link.compound {
            // `Ball::compute_aabb` at pos12, loosened.
            let aabb2 = Aabb::new(
                center12 + Vector::splat(-ball.radius),
                center12 + Vector::splat(ball.radius),
            )
            .loosened(prediction);
            let mut best: Option<(usize, BallHit)> = None;
            for (k, part) in link.parts.iter().enumerate() {
                if !part.aabb.intersects(&aabb2) {
                    continue;
                }
                // part.pose.inv_mul(&pos12).translation.
                let center = part.inv_rotation * (center12 - part.pose.translation);
                if let Some(hit) = ball_hit(part, center, ball, prediction)
                    && best.is_none_or(|b| hit.dist < b.1.dist)
                {
                    best = Some((k, hit));
                }
            }
            best?
        } else {
            (0, ball_hit(&link.parts[0], center12, ball, prediction)?)
        };
        let part = &link.parts[k];
        // The contact's second point, in the ball's frame: the rest of
        // `contact_convex_polyhedron_ball`, with the rotation of `pos12` (and of the part's
        // `inv_mul` for a compound).
        let rot12 = inv_rot1 * pos2.rotation;
        let rot = if link.compound {
            part.inv_rotation * rot12
        } else {
            rot12
        };
        let normal2 = rot.inverse() * -hit.normal1;
        let point2 = normal2 * ball.radius;
        let point1 = if link.compound {
            part.pose * hit.point1
        } else {
            hit.point1
        };
        Some(LinkProximity {
            on_link: vec_to_point(*pose * point1),
            on_obstacle: vec_to_point(*pos2 * point2),
            distance: hit.dist,
        })
    }

    /// parry's dispatched `contact` between one part and obstacle `index` at `pos12` (the
    /// obstacle in the part's frame).
    fn part_contact(
        &self,
        part: &LinkPart,
        pos12: &Pose,
        index: usize,
        prediction: Real,
    ) -> Option<Contact> {
        match &self.balls[index] {
            Some(ball) if part.convex_vs_ball => {
                contact_convex_polyhedron_ball(pos12, &*part.shape, ball, prediction)
            }
            _ => DefaultQueryDispatcher
                .contact(pos12, &*part.shape, &*self.shapes[index], prediction)
                .ok()?,
        }
    }
}

/// A convex part against a ball, in the part's frame, as far as the distance decides.
#[derive(Clone, Copy)]
struct BallHit {
    point1: Vector,
    normal1: Vector,
    dist: Real,
}

/// The first half of parry's `contact_convex_polyhedron_ball` (the same operations in the same
/// order) for the ball's centre at `center` in the part's frame: the projection, the distance
/// and the part's normal, when the distance is within `prediction`.
#[inline(always)]
fn ball_hit(part: &LinkPart, center: Vector, ball: &Ball, prediction: Real) -> Option<BallHit> {
    let (proj, f1) = match &part.cylinder {
        Some(cylinder) => cylinder.project_local_point_and_get_feature(center),
        None => part.shape.project_local_point_and_get_feature(center),
    };
    let (dir1, len) = (proj.point - center).normalize_and_length();
    let (dist, normal1) = if len >= parry3d_f64::math::DEFAULT_EPSILON {
        if proj.is_inside {
            (-len - ball.radius, dir1)
        } else {
            (len - ball.radius, -dir1)
        }
    } else {
        let normal1 = part
            .shape
            .feature_normal_at_point(proj.subshape, f1, proj.point)
            .or_else(|| proj.point.try_normalize())
            .unwrap_or(Vector::Y);
        (-ball.radius, normal1)
    };
    (dist <= prediction).then_some(BallHit {
        point1: proj.point,
        normal1,
        dist,
    })
}

/// Beyond this (m) a link and an obstacle are not compared at all.
const FAR: f64 = 1e3;

#[cfg(test)]
mod tests {
    use super::*;

    fn ball(pos: [f64; 3]) -> ObstacleSpec {
        ObstacleSpec {
            name: "b".into(),
            shape: ObstacleShape::Ball { radius: 0.1 },
            position: pos,
            rpy: [0.0; 3],
            motion: None,
        }
    }

    #[test]
    fn validate_rejects_bad_sizes_and_nan() {
        assert!(ball([0.0; 3]).validate().is_ok());
        let mut s = ball([0.0; 3]);
        s.shape = ObstacleShape::Ball { radius: -1.0 };
        assert!(s.validate().unwrap_err().contains("radius"));
        let mut s = ball([f64::NAN, 0.0, 0.0]);
        assert!(s.validate().unwrap_err().contains("position"));
        s.position = [0.0; 3];
        s.motion = Some(Motion::Sine {
            amplitude: [0.1, 0.0, 0.0],
            period: 0.0,
        });
        assert!(s.validate().unwrap_err().contains("period"));
        s.shape = ObstacleShape::Cuboid {
            half_extents: [0.1, f64::INFINITY, 0.1],
        };
        s.motion = None;
        assert!(s.validate().unwrap_err().contains("half_extents.y"));
        assert!(validate_obstacles(&[ball([0.0; 3]), ball([1.0; 3])]).is_err());
    }

    /// The field's closed form for a ball (a point at radius 0), wherever the segment lies:
    /// never farther than any of 2,001 samples along it, and equal to the golden-section
    /// search (the default, through a field that hides the closed form) to 1e-9.
    #[test]
    fn a_balls_segment_parameter_is_the_segments_nearest_point() {
        /// The same obstacles without their closed form.
        struct Searched<'a>(&'a ObstacleSet);
        impl ObstacleField for Searched<'_> {
            fn len(&self) -> usize {
                self.0.len()
            }
            fn closest(&self, index: usize, p: &Point3<f64>) -> Proximity {
                self.0.closest(index, p)
            }
            fn name(&self, index: usize) -> &str {
                self.0.name(index)
            }
        }
        let mut unit = fixtures::uniform(0x2545_f491_4f6c_dd1d_u64);
        let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * unit();
        for case in 0..300 {
            let spec = ObstacleSpec {
                name: "b".into(),
                shape: ObstacleShape::Ball {
                    radius: if case % 5 == 0 {
                        0.0
                    } else {
                        uniform(0.01, 0.2)
                    },
                },
                position: [uniform(-0.5, 0.5), uniform(-0.5, 0.5), uniform(-0.5, 0.5)],
                rpy: [uniform(-3.0, 3.0), uniform(-1.5, 1.5), uniform(-3.0, 3.0)],
                motion: None,
            };
            let set = ObstacleSet::new(&[spec]);
            let mut point =
                || Point3::new(uniform(-0.6, 0.6), uniform(-0.6, 0.6), uniform(-0.6, 0.6));
            let a = point();
            // Every seventh segment has zero length.
            let b = if case % 7 == 0 { a } else { point() };
            let s = set
                .segment_parameter(0, &a, &b)
                .expect("a ball has the closed form");
            assert!((0.0..=1.0).contains(&s), "{s}");
            let at = |s: f64| a + (b - a) * s;
            let d = set.closest(0, &at(s)).distance;
            let sampled = (0..=2000)
                .map(|k| set.closest(0, &at(k as f64 / 2000.0)).distance)
                .fold(f64::INFINITY, f64::min);
            assert!(d <= sampled + 1e-12, "case {case}: {d} > {sampled}");
            let (s_both, n_both) = control::tasks::nearest_on_segment(&set, &a, &b);
            assert_eq!((s_both, n_both.distance), (s, d));
            let (_, searched) = control::tasks::nearest_on_segment(&Searched(&set), &a, &b);
            assert!(
                d <= searched.distance + 1e-15,
                "case {case}: {d} > {}",
                searched.distance
            );
            assert!(
                searched.distance - d < 1e-9,
                "case {case}: {d} vs {}",
                searched.distance
            );
        }
        // Other shapes are searched.
        let mut cuboid = ball([0.0; 3]);
        cuboid.shape = ObstacleShape::Cuboid {
            half_extents: [0.1, 0.2, 0.3],
        };
        let set = ObstacleSet::new(&[cuboid]);
        let (a, b) = (Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0));
        assert_eq!(set.segment_parameter(0, &a, &b), None);
    }

    #[test]
    fn cylinder_axis_is_local_z() {
        let s = ObstacleSpec {
            name: "c".into(),
            shape: ObstacleShape::Cylinder {
                radius: 0.1,
                half_height: 0.5,
            },
            position: [0.0; 3],
            rpy: [0.0; 3],
            motion: None,
        };
        let set = ObstacleSet::new(&[s]);
        // Along z the surface is the cap at 0.5; along y the side at 0.1.
        let pz = set.closest(0, &Point3::new(0.0, 0.0, 1.0));
        assert!((pz.distance - 0.5).abs() < 1e-12, "{pz:?}");
        let py = set.closest(0, &Point3::new(0.0, 1.0, 0.0));
        assert!((py.distance - 0.9).abs() < 1e-12, "{py:?}");
    }

    #[test]
    fn nalgebra_parry_pose_round_trip() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -0.5, 1.1),
        );
        let back = pose_to_iso(&iso_to_pose(&iso));
        assert!((back.to_homogeneous() - iso.to_homogeneous()).norm() < 1e-14);
        let p = Point3::new(0.4, 0.5, -0.6);
        let via_parry = vec_to_point(iso_to_pose(&iso).transform_point(point_to_vec(&p)));
        assert!((via_parry - iso * p).norm() < 1e-14);
    }

    /// `link_contact` is parry's `contact` taken apart (no dispatch, a compound's parts asked
    /// directly, against a ball only the winning part's rotations): for links that are one
    /// shape or compounds of one to five parts (cylinders as the LWR4's, a box, a ball, a
    /// capsule, a convex hull) against every obstacle shape, at random poses and with bounds
    /// that cut queries off, and for balls centred on a link's surface, the same points and
    /// distance bit for bit as `parry3d_f64::query::contact` on the link's whole shape.
    #[test]
    fn link_contact_is_parrys_contact_bit_for_bit() {
        let mut uniform = fixtures::uniform(0x9e37_79b9_7f4a_7c15_u64);
        let at = |x: f64, y: f64, z: f64, roll: f64| {
            Pose::from_parts(
                Vector::new(x, y, z),
                Rotation::from_axis_angle(Vector::X, roll),
            )
        };
        let cylinder = SharedShape::cylinder(0.05, 0.07);
        let hull = SharedShape::convex_hull(&[
            Vector::new(0.1, 0.0, 0.0),
            Vector::new(-0.05, 0.08, 0.02),
            Vector::new(-0.04, -0.07, 0.03),
            Vector::new(0.0, 0.01, 0.2),
            Vector::new(0.02, -0.01, -0.1),
        ])
        .expect("a hull");
        let shapes = [
            SharedShape::compound(vec![(at(0.0, 0.0, 0.1, 1.2), cylinder.clone())]),
            SharedShape::compound(vec![
                (at(0.0, 0.0, 0.1, 1.5), cylinder.clone()),
                (at(0.0, 0.05, 0.2, 0.3), SharedShape::cylinder(0.06, 0.065)),
            ]),
            SharedShape::compound(vec![
                (at(0.0, 0.0, 0.0, 0.0), SharedShape::ball(0.05)),
                (at(0.1, 0.0, 0.1, 0.4), SharedShape::cuboid(0.05, 0.02, 0.1)),
                (at(-0.1, 0.1, 0.0, -0.7), cylinder.clone()),
            ]),
            SharedShape::compound(
                (0..5)
                    .map(|k| {
                        let k = k as f64;
                        (at(0.05 * k, -0.03 * k, 0.1 * k, 0.3 * k), cylinder.clone())
                    })
                    .collect(),
            ),
            hull.clone(),
            SharedShape::compound(vec![(at(0.0, 0.02, 0.0, 0.5), hull)]),
            SharedShape::ball(0.06),
            SharedShape::capsule_z(0.1, 0.04),
            SharedShape::cuboid(0.05, 0.02, 0.1),
        ];
        let links = shapes
            .iter()
            .map(|shape| {
                let sphere = shape.compute_local_bounding_sphere();
                Some(LinkShape {
                    shape: shape.clone(),
                    center: sphere.center,
                    radius: sphere.radius,
                })
            })
            .collect();
        let arm = ArmGeometry { links };
        let obstacles = [
            ObstacleShape::Ball { radius: 0.04 },
            ObstacleShape::Ball { radius: 0.0 },
            ObstacleShape::Cuboid {
                half_extents: [0.05, 0.1, 0.03],
            },
            ObstacleShape::Capsule {
                radius: 0.03,
                half_height: 0.08,
            },
            ObstacleShape::Cylinder {
                radius: 0.04,
                half_height: 0.06,
            },
        ];
        let bits = |lp: Option<LinkProximity>| {
            lp.map(|lp| {
                let (a, b) = (lp.on_link, lp.on_obstacle);
                [lp.distance, a.x, a.y, a.z, b.x, b.y, b.z].map(f64::to_bits)
            })
        };
        let parrys = |set: &ObstacleSet, pose: &Pose, frame: usize, index: usize, bound: f64| {
            let link = set.arm.links[frame].as_ref().unwrap();
            parry3d_f64::query::contact(
                pose,
                &*link.shape,
                &set.shape_world[index],
                &*set.shapes[index],
                bound.clamp(0.0, FAR),
            )
            .unwrap()
            .map(|c| LinkProximity {
                on_link: vec_to_point(c.point1),
                on_obstacle: vec_to_point(c.point2),
                distance: c.dist,
            })
        };
        // (found, cut off), by all queries and by those against a ball that take
        // `ball_contact`.
        let (mut found, mut cut_off, mut ball_found, mut ball_cut_off) = (0, 0, 0, 0);
        for _ in 0..300 {
            let specs: Vec<ObstacleSpec> = obstacles
                .iter()
                .enumerate()
                .map(|(i, shape)| ObstacleSpec {
                    name: format!("o{i}"),
                    shape: shape.clone(),
                    position: [0.0; 3].map(|_: f64| 0.7 * uniform() - 0.35),
                    rpy: [3.0 * uniform(), 3.0 * uniform(), 3.0 * uniform()],
                    motion: None,
                })
                .collect();
            let set = ObstacleSet::new(&specs).with_arm(arm.clone());
            let frame_pose = Isometry3::from_parts(
                Translation3::new(0.1 * uniform(), 0.1 * uniform(), 0.1 * uniform()),
                UnitQuaternion::from_euler_angles(3.0 * uniform(), 3.0 * uniform(), uniform()),
            );
            let pose = iso_to_pose(&frame_pose);
            for frame in 0..arm.links.len() {
                for index in 0..set.len() {
                    let via_ball = set.balls[index].is_some()
                        && set.link_parts[frame].as_ref().unwrap().convex_vs_ball;
                    for max_distance in [f64::INFINITY, 0.1, 0.02, 0.0, -0.01] {
                        let direct = set.link_contact(frame, &pose, index, max_distance);
                        let parry = parrys(&set, &pose, frame, index, max_distance);
                        assert_eq!(
                            bits(direct),
                            bits(parry),
                            "link {frame}, obstacle {index}, bound {max_distance}: \
                             {direct:?} against parry's {parry:?}"
                        );
                        found += usize::from(direct.is_some());
                        cut_off += usize::from(direct.is_none());
                        ball_found += usize::from(via_ball && direct.is_some());
                        ball_cut_off += usize::from(via_ball && direct.is_none());
                    }
                }
            }
        }
        // Both answers are exercised, on every link and obstacle shape, and through the
        // ball's path.
        assert!(
            found > 5000 && cut_off > 5000,
            "{found} found, {cut_off} cut off"
        );
        assert!(
            ball_found > 2000 && ball_cut_off > 2000,
            "{ball_found} found, {ball_cut_off} cut off against balls"
        );
        // A ball's centre on the cuboid link's surface (its projection is itself, so the
        // normal comes from the feature): a face, an edge, a corner.
        let cuboid = shapes.len() - 1;
        for at in [[0.05, 0.0, 0.0], [0.0, 0.02, -0.1], [0.05, -0.02, 0.1]] {
            let set = ObstacleSet::new(&[ObstacleSpec::fixed(
                "on",
                ObstacleShape::Ball { radius: 0.04 },
                at,
            )])
            .with_arm(arm.clone());
            assert!(set.link_parts[cuboid].as_ref().unwrap().convex_vs_ball);
            let direct = set.link_contact(cuboid, &Pose::IDENTITY, 0, f64::INFINITY);
            assert_eq!(direct.map(|d| d.distance), Some(-0.04), "{at:?}");
            let parry = parrys(&set, &Pose::IDENTITY, cuboid, 0, f64::INFINITY);
            assert_eq!(
                bits(direct),
                bits(parry),
                "{at:?}: {direct:?} against {parry:?}"
            );
        }
    }
}
