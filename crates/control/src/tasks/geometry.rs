//! Geometry of the collision tasks: nearest obstacle, the direction eta and the repulsive
//! velocities of eqs. (5), (6) and (10).

use crate::config::Repulsion;
use crate::obstacle::ObstacleField;
use nalgebra::{Isometry3, Point3, Vector3};

/// The nearest obstacle to a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// Index of the obstacle in the field; `None` without obstacles.
    pub index: Option<usize>,
    /// Signed distance to its surface (infinite when there is no obstacle).
    pub distance: f64,
    /// Closest point of its surface, world frame.
    pub closest: Point3<f64>,
}

impl Nearest {
    /// No obstacle: infinitely far.
    pub const NONE: Nearest = Nearest {
        index: None,
        distance: f64::INFINITY,
        closest: Point3::new(0.0, 0.0, 0.0),
    };
}

/// The nearest of all obstacles to `p` (docs/ARCHITECTURE.md D10: each control point takes its nearest one).
pub fn nearest(obstacles: &dyn ObstacleField, p: &Point3<f64>) -> Nearest {
    let mut best = Nearest::NONE;
    for i in 0..obstacles.len() {
        let prox = obstacles.closest(i, p);
        // A NaN distance never wins; a finite one always beats the initial infinity.
        if prox.distance < best.distance {
            best = Nearest {
                index: Some(i),
                distance: prox.distance,
                closest: prox.point,
            };
        }
    }
    best
}

/// The point of chain frame `frame`'s collision geometry (at `pose`) nearest to the obstacles,
/// and that obstacle ([`ObstacleField::nearest_to_link`]). Without any obstacle within the
/// field's reach, the frame's origin and [`Nearest::NONE`].
pub fn nearest_to_link(
    obstacles: &dyn ObstacleField,
    frame: usize,
    pose: &Isometry3<f64>,
) -> (Point3<f64>, Nearest) {
    match obstacles.nearest_to_link(frame, pose) {
        Some((i, lp)) => (
            lp.on_link,
            Nearest {
                index: Some(i),
                distance: lp.distance,
                closest: lp.on_obstacle,
            },
        ),
        None => (Point3::from(pose.translation.vector), Nearest::NONE),
    }
}

/// eta: the unit vector that points away from the obstacle at `p`, i.e. from the closest
/// surface point towards `p` outside, and the reverse inside (distance < 0). At the surface
/// itself the direction is undefined and `fallback` (last tick's eta) is returned.
pub fn away_direction(p: &Point3<f64>, nearest: &Nearest, fallback: Vector3<f64>) -> Vector3<f64> {
    let d = p - nearest.closest;
    match d.try_normalize(1e-12) {
        Some(u) if nearest.distance >= 0.0 => u,
        Some(u) => -u,
        None => fallback,
    }
}

/// The nearest obstacle to `p` and eq. (5) summed over every obstacle within reach (2 rho,
/// where eq. (6) has fallen to V_max / (1 + e^(3 alpha))): r_dot_o = sum_j v(P, O_j) eta_j,
/// in one pass over the obstacles. `fallback` is last tick's eta, for a point on a surface.
pub fn nearest_with_repulsion(
    obstacles: &dyn ObstacleField,
    p: &Point3<f64>,
    repulsion: &Repulsion,
    fallback: Vector3<f64>,
) -> (Nearest, Vector3<f64>) {
    let mut best = Nearest::NONE;
    let mut v = Vector3::zeros();
    for i in 0..obstacles.len() {
        let prox = obstacles.closest(i, p);
        let here = Nearest {
            index: Some(i),
            distance: prox.distance,
            closest: prox.point,
        };
        if prox.distance < best.distance {
            best = here;
        }
        if prox.distance.is_finite() && prox.distance < 2.0 * repulsion.rho {
            v += away_direction(p, &here, fallback) * repulsion.gain(prox.distance);
        }
    }
    (best, v)
}

/// The point of the segment `a`-`b` nearest to the obstacles: for each obstacle the segment
/// parameter of its field's closed form ([`ObstacleField::segment_parameter`]), else a
/// golden-section search on the distance (convex along a segment for a convex obstacle); the
/// nearest kept. Returns the segment parameter s in [0, 1] and the point's nearest obstacle.
pub fn nearest_on_segment(
    obstacles: &dyn ObstacleField,
    a: &Point3<f64>,
    b: &Point3<f64>,
) -> (f64, Nearest) {
    let at = |s: f64| a + (b - a) * s;
    let mut best = (0.0, Nearest::NONE);
    for i in 0..obstacles.len() {
        let mut keep = |s: f64| {
            let prox = obstacles.closest(i, &at(s));
            if prox.distance < best.1.distance {
                best = (
                    s,
                    Nearest {
                        index: Some(i),
                        distance: prox.distance,
                        closest: prox.point,
                    },
                );
            }
        };
        match obstacles.segment_parameter(i, a, b) {
            Some(s) if (0.0..=1.0).contains(&s) => keep(s),
            _ => {
                let (lo, hi) = golden_section(|s| obstacles.closest(i, &at(s)).distance);
                // The ends are candidates too: the minimum of a convex function may sit on one.
                for s in [0.5 * (lo + hi), 0.0, 1.0] {
                    keep(s);
                }
            }
        }
    }
    best
}

/// The parameter s in [0, 1] of the point of the segment `a`-`b` nearest the point `c`:
/// `(c - a) . (b - a) / |b - a|^2` clamped to the segment, 0 for a segment of zero length; NaN
/// only for a non-finite input. A ball's or a point's [`ObstacleField::segment_parameter`].
pub fn segment_parameter_of_point(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return 0.0;
    }
    ((c - a).dot(&ab) / len2).clamp(0.0, 1.0)
}

/// The bracket `[lo, hi]` of [0, 1] that a golden-section search leaves around the minimum
/// of `dist`.
fn golden_section(dist: impl Fn(f64) -> f64) -> (f64, f64) {
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    const ITERATIONS: usize = 24;
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (dist(x1), dist(x2));
    for _ in 0..ITERATIONS {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = dist(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = dist(x2);
        }
    }
    (lo, hi)
}
