use crate::bounding_volume;
use crate::bounding_volume::Aabb;
use crate::math::Pose;
#[cfg(feature = "dim3")]
use crate::math::Matrix;
use crate::shape::Segment;
#[cfg(feature = "dim3")]
use crate::shape::{Cone, Cylinder};

#[cfg(feature = "dim3")]
impl Cone {
    /// Computes the world-space [`Aabb`] of this cone, transformed by `pos`.
    #[inline]
    pub fn aabb(&self, pos: &Pose) -> Aabb {
        bounding_volume::details::support_map_aabb(pos, self)
    }

    /// Computes the local-space [`Aabb`] of this cone.
    #[inline]
    pub fn local_aabb(&self) -> Aabb {
        bounding_volume::details::local_support_map_aabb(self)
    }
}

#[cfg(feature = "dim3")]
impl Cylinder {
    /// Computes the world-space [`Aabb`] of this cylinder, transformed by `pos`.
    ///
    /// In closed form, the box of the support map without its six support points: along a
    /// world axis `e`, the cylinder reaches `h |u_y| + r sqrt(u_x² + u_z²)` from its centre,
    /// where `u = Rᵀ e` is that axis in the cylinder's frame (`R` the rotation of `pos`, `h`
    /// the half height along the local `y` axis, `r` the radius).
    #[inline]
    pub fn aabb(&self, pos: &Pose) -> Aabb {
        // Row `i` of `rot` is `Rᵀ eᵢ`: the columns' `i`-th components are its `x`, `y`, `z`.
        let rot = Matrix::from_quat(pos.rotation);
        let (x, y, z) = (rot.x_axis, rot.y_axis, rot.z_axis);
        let half = y.abs() * self.half_height + (x * x + z * z).sqrt() * self.radius;
        Aabb::new(pos.translation - half, pos.translation + half)
    }

    /// Computes the local-space [`Aabb`] of this cylinder.
    #[inline]
    pub fn local_aabb(&self) -> Aabb {
        bounding_volume::details::local_support_map_aabb(self)
    }
}

impl Segment {
    /// Computes the world-space [`Aabb`] of this segment, transformed by `pos`.
    #[inline]
    pub fn aabb(&self, pos: &Pose) -> Aabb {
        self.transformed(pos).local_aabb()
    }

    /// Computes the local-space [`Aabb`] of this segment.
    #[inline]
    pub fn local_aabb(&self) -> Aabb {
        bounding_volume::details::local_support_map_aabb(self)
    }
}

#[cfg(test)]
#[cfg(feature = "dim3")]
mod test {
    use crate::bounding_volume::details::support_map_aabb;
    use crate::math::{Pose, Real, Rotation, Vector};
    use crate::shape::Cylinder;

    /// The closed-form box is the support map's, up to rounding, over poses that include the
    /// axis-aligned ones (where a square root's argument is zero).
    #[test]
    fn cylinder_aabb_matches_support_map_aabb() {
        let cylinder = Cylinder::new(0.35, 0.12);
        let angles = [0.0, 0.3, -1.1, core::f64::consts::FRAC_PI_2 as Real, 2.5];
        let mut count = 0;
        for &a in &angles {
            for &b in &angles {
                for &c in &angles {
                    let pos = Pose::from_parts(
                        Vector::new(0.4, -1.2, 2.0),
                        Rotation::from_euler(glamx::EulerRot::XYZ, a, b, c),
                    );
                    let got = cylinder.aabb(&pos);
                    let expected = support_map_aabb(&pos, &cylinder);
                    let error = (got.mins - expected.mins)
                        .abs()
                        .max((got.maxs - expected.maxs).abs())
                        .max_element();
                    assert!(error < 1.0e-12, "pose {pos:?}: {got:?} against {expected:?}");
                    count += 1;
                }
            }
        }
        assert_eq!(count, 125);
    }
}
