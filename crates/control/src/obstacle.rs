//! How obstacle geometry reaches the controller: a small trait, so `control` depends on no
//! physics engine. `sim` implements it with parry point and shape-shape queries against the
//! obstacles' current poses; tests implement it with analytic spheres. [`ObstacleShape`] is the
//! plain geometry a scene gives an obstacle, shared by the simulator (parry, Rapier) and the
//! recorder (drawing).

use nalgebra::{Isometry3, Point3};

/// The closest point of one obstacle's surface to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proximity {
    /// Closest point on the obstacle's surface, world frame.
    pub point: Point3<f64>,
    /// Signed distance from the query point to the surface: positive outside, negative inside.
    pub distance: f64,
}

/// The closest points between a link's collision geometry and one obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkProximity {
    /// The point of the link's geometry nearest the obstacle (deepest inside it when they
    /// intersect), world frame.
    pub on_link: Point3<f64>,
    /// The point of the obstacle's surface nearest the link, world frame.
    pub on_obstacle: Point3<f64>,
    /// Signed distance between the two shapes: positive apart, minus the penetration depth
    /// when they intersect.
    pub distance: f64,
}

/// Obstacle geometry in the obstacle's own frame. Capsule and cylinder axes lie along local z
/// (as URDF shapes); `half_height` is half the length of the cylindrical part.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Deserialize),
    serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum ObstacleShape {
    /// A sphere.
    Ball {
        /// Radius (m).
        radius: f64,
    },
    /// A box.
    Cuboid {
        /// Half sizes along the local x, y and z axes (m).
        #[cfg_attr(feature = "serde", serde(deserialize_with = "crate::de::exact"))]
        half_extents: [f64; 3],
    },
    /// A cylinder with hemispherical caps, axis along local z.
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Half the length of the cylindrical part, along local z (m).
        half_height: f64,
    },
    /// A flat-ended cylinder, axis along local z.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half the length of the cylindrical part, along local z (m).
        half_height: f64,
    },
}

/// A set of obstacles at their poses for the current tick.
pub trait ObstacleField {
    /// Number of obstacles.
    fn len(&self) -> usize;

    /// True when there are no obstacles.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Closest surface point of obstacle `index` to the world point `p`.
    fn closest(&self, index: usize, p: &Point3<f64>) -> Proximity;

    /// A name for obstacle `index` (logged and printed).
    fn name(&self, index: usize) -> &str;

    /// The parameter `s` in `[0, 1]` of the point `a + s (b - a)` of the segment `a`-`b`
    /// (world frame) whose signed distance to obstacle `index` is the smallest, when the
    /// field has it in closed form (for a ball, the projection of its centre onto the segment,
    /// clamped to it). The default, `None`, lets [`crate::tasks::nearest_on_segment`] search for it;
    /// so does an answer outside `[0, 1]` or NaN (a non-finite input).
    fn segment_parameter(&self, _index: usize, _a: &Point3<f64>, _b: &Point3<f64>) -> Option<f64> {
        None
    }

    /// Closest points between obstacle `index` and the collision geometry of the chain frame
    /// `frame` (its [`kinematics::FrameId::index`]) at the world pose `frame_pose`, if the field
    /// knows that link's geometry and the two are closer than `max_distance` (a bound the
    /// caller already has; infinite for none). The default knows no link geometry.
    fn closest_to_link(
        &self,
        _frame: usize,
        _frame_pose: &Isometry3<f64>,
        _index: usize,
        _max_distance: f64,
    ) -> Option<LinkProximity> {
        None
    }

    /// The obstacle nearest to the collision geometry of chain frame `frame` at `frame_pose`,
    /// with their closest points ([`ObstacleField::closest_to_link`]): the lowest index among
    /// equally near ones; `None` when the field knows no geometry for the link or no obstacle
    /// is within reach. The default asks each obstacle in turn, with the best distance so far
    /// as its bound; a field that can bound the distances cheaply may ask in another order.
    fn nearest_to_link(
        &self,
        frame: usize,
        frame_pose: &Isometry3<f64>,
    ) -> Option<(usize, LinkProximity)> {
        let mut best: Option<(usize, LinkProximity)> = None;
        for i in 0..self.len() {
            let bound = best.map_or(f64::INFINITY, |b| b.1.distance);
            if let Some(lp) = self.closest_to_link(frame, frame_pose, i, bound)
                && lp.distance < bound
            {
                best = Some((i, lp));
            }
        }
        best
    }

    /// Whether [`ObstacleField::closest_to_link`] knows the geometry of chain frame `frame`.
    fn has_link_geometry(&self, _frame: usize) -> bool {
        false
    }
}
