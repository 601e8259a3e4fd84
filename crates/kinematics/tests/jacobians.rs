//! Every Jacobian matches central finite differences of the forward kinematics.

mod common;

use common::{Rng, lwr4_path};
use kinematics::{
    Chain, FrameId, KinematicsData, SIN_PHI_MIN, forward_kinematics, frame_jacobian,
    link_axis_elevation, point_jacobian, point_world,
};
use nalgebra::{Matrix3xX, Matrix6xX, RowDVector, Vector3};

const H: f64 = 1e-6;
const TOL: f64 = 1e-6;

/// A chain exercising every joint kind and code path: a revolute joint about a slanted axis,
/// a prismatic joint, fixed joints between moving ones (folded), a continuous joint, rpy origins.
const MIXED: &str = r#"<robot name="mixed">
  <link name="base"/><link name="a"/><link name="a_fixed"/><link name="b"/><link name="c"/>
  <link name="d"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.2 0.4 -0.3"/><axis xyz="1 2 -0.5"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="f1" type="fixed"><parent link="a"/><child link="a_fixed"/>
    <origin xyz="0.05 0.3 -0.1" rpy="-0.7 0.1 1.2"/></joint>
  <joint name="j2" type="prismatic"><parent link="a_fixed"/><child link="b"/>
    <origin xyz="0 0.2 0.1" rpy="0.5 0 0.3"/><axis xyz="0 1 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j3" type="continuous"><parent link="b"/><child link="c"/>
    <origin xyz="0.3 0 0" rpy="0 -0.9 0"/><axis xyz="0 0 1"/></joint>
  <joint name="j4" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0 0 0.25" rpy="1.1 0.2 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="f2" type="fixed"><parent link="d"/><child link="tip"/>
    <origin xyz="0.1 0.05 0.2" rpy="0.3 0.3 0.3"/></joint>
</robot>"#;

fn lwr4() -> Chain {
    Chain::from_urdf_file(&lwr4_path(), "link_0", "flange").unwrap()
}

fn mixed() -> Chain {
    Chain::from_urdf_str(MIXED, "base", "tip").unwrap()
}

fn fk(chain: &Chain, q: &[f64]) -> KinematicsData {
    let mut data = KinematicsData::new(chain);
    forward_kinematics(chain, &mut data, q);
    data
}

/// Central difference of `f` along joint j.
fn central<T>(q: &[f64], j: usize, f: impl Fn(&[f64]) -> T, diff: impl Fn(T, T) -> T) -> T {
    let mut plus = q.to_vec();
    let mut minus = q.to_vec();
    plus[j] += H;
    minus[j] -= H;
    diff(f(&plus), f(&minus))
}

fn check_point_jacobians(chain: &Chain, seed: u64) {
    let mut rng = Rng::new(seed);
    let n = chain.dof();
    let mut jac = Matrix3xX::zeros(n);
    for _ in 0..50 {
        let q = rng.configuration(n);
        let data = fk(chain, &q);
        for f in 0..chain.frames().len() {
            let frame = chain.frame(&chain.frames()[f].name).unwrap();
            let p = Vector3::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
            );
            point_jacobian(chain, &data, frame, &p, &mut jac);
            for j in 0..n {
                let fd = central(
                    &q,
                    j,
                    |q| point_world(chain, &fk(chain, q), frame, &p).coords,
                    |a, b| (a - b) / (2.0 * H),
                );
                let err = (jac.column(j) - fd).norm();
                assert!(err < TOL, "frame {f} joint {j}: error {err:e}");
            }
        }
    }
}

fn check_frame_jacobians(chain: &Chain, seed: u64) {
    let mut rng = Rng::new(seed);
    let n = chain.dof();
    let mut jac = Matrix6xX::zeros(n);
    for _ in 0..50 {
        let q = rng.configuration(n);
        let data = fk(chain, &q);
        for f in 0..chain.frames().len() {
            let frame = FrameId::clone(&chain.frame(&chain.frames()[f].name).unwrap());
            frame_jacobian(chain, &data, frame, &mut jac);
            for j in 0..n {
                let pose = |q: &[f64]| *fk(chain, q).frame_pose(frame);
                let mut plus = q.clone();
                let mut minus = q.clone();
                plus[j] += H;
                minus[j] -= H;
                let (a, b) = (pose(&plus), pose(&minus));
                let linear = (a.translation.vector - b.translation.vector) / (2.0 * H);
                // world-aligned angular velocity: log(R+ R-^T) / 2h
                let angular = (a.rotation * b.rotation.inverse()).scaled_axis() / (2.0 * H);
                let col = jac.column(j);
                let err_lin = (col.fixed_rows::<3>(0) - linear).norm();
                let err_ang = (col.fixed_rows::<3>(3) - angular).norm();
                assert!(
                    err_lin < TOL && err_ang < TOL,
                    "frame {f} joint {j}: {err_lin:e} {err_ang:e}"
                );
            }
        }
    }
}

#[test]
fn lwr4_point_jacobians_match_finite_differences() {
    check_point_jacobians(&lwr4(), 10);
}

#[test]
fn mixed_chain_point_jacobians_match_finite_differences() {
    check_point_jacobians(&mixed(), 11);
}

#[test]
fn lwr4_frame_jacobians_match_finite_differences_linear_and_angular() {
    check_frame_jacobians(&lwr4(), 12);
}

#[test]
fn mixed_chain_frame_jacobians_match_finite_differences_linear_and_angular() {
    check_frame_jacobians(&mixed(), 13);
}

/// phi computed independently from the two frame origins: acos(p_z / ||p||).
fn phi_of(chain: &Chain, q: &[f64], from: FrameId, to: FrameId) -> f64 {
    let data = fk(chain, q);
    let p = data.frame_pose(to).translation.vector - data.frame_pose(from).translation.vector;
    (p.z / p.norm()).acos()
}

#[test]
fn elevation_jacobians_of_cos_phi_and_phi_match_finite_differences() {
    let chain = lwr4();
    let (from, to) = (
        chain.frame("link_5").unwrap(),
        chain.frame("link_6").unwrap(),
    );
    let mut rng = Rng::new(14);
    let mut jac = RowDVector::zeros(7);
    let mut tested = 0;
    while tested < 200 {
        let q = rng.configuration(7);
        let phi = phi_of(&chain, &q, from, to);
        if !(0.05..std::f64::consts::PI - 0.05).contains(&phi) {
            continue; // away from the singular poses here; see the near-vertical tests
        }
        tested += 1;
        let data = fk(&chain, &q);
        let e = link_axis_elevation(&chain, &data, from, to, &mut jac);
        assert!((e.phi - phi).abs() < 1e-12);
        assert!((e.cos_phi - phi.cos()).abs() < 1e-12);
        for j in 0..7 {
            let phi_j = |q: &[f64]| phi_of(&chain, q, from, to);
            let fd_phi = central(&q, j, phi_j, |a, b| (a - b) / (2.0 * H));
            let fd_cos = central(&q, j, |q| phi_j(q).cos(), |a, b| (a - b) / (2.0 * H));
            assert!((jac[j] - fd_cos).abs() < TOL, "eq. (8), joint {j}");
            let dphi = e.phi_jacobian_factor() * jac[j];
            assert!((dphi - fd_phi).abs() < TOL, "eq. (7), joint {j}");
        }
    }
}

#[test]
fn elevation_between_frames_on_different_bodies_of_the_mixed_chain_matches_finite_differences() {
    let chain = mixed();
    let (from, to) = (chain.frame("a_fixed").unwrap(), chain.frame("tip").unwrap());
    let mut rng = Rng::new(15);
    let mut jac = RowDVector::zeros(chain.dof());
    for _ in 0..100 {
        let q = rng.configuration(chain.dof());
        let data = fk(&chain, &q);
        link_axis_elevation(&chain, &data, from, to, &mut jac);
        for j in 0..chain.dof() {
            let fd = central(
                &q,
                j,
                |q| phi_of(&chain, q, from, to).cos(),
                |a, b| (a - b) / (2.0 * H),
            );
            assert!((jac[j] - fd).abs() < TOL, "joint {j}");
        }
    }
}

/// With the upper arm vertical (q2 = 0), joint 4 tilts the forearm by exactly |q4|.
fn near_vertical(q4: f64) -> (kinematics::Elevation, RowDVector<f64>) {
    let chain = lwr4();
    let q = [0.3, 0.0, -0.4, q4, 0.5, 0.2, 0.1];
    let data = fk(&chain, &q);
    let mut jac = RowDVector::zeros(7);
    let e = link_axis_elevation(
        &chain,
        &data,
        chain.frame("link_5").unwrap(),
        chain.frame("link_6").unwrap(),
        &mut jac,
    );
    (e, jac)
}

#[test]
fn near_vertical_eq8_vanishes_like_sin_phi_while_eq7_stays_unit() {
    for eps in [1e-2, 1e-3, 1e-4, 1e-5] {
        let (e, jac_cos) = near_vertical(eps);
        assert!(
            (e.phi - eps).abs() < 1e-12 * eps.max(1e-3),
            "phi {} vs {eps}",
            e.phi
        );
        // eq. (8): d cos(phi)/dq4 = -sin(phi) -> 0
        assert!((jac_cos[3] + eps.sin()).abs() < 1e-9, "{}", jac_cos[3]);
        // eq. (7): d phi/dq4 = 1 however small phi is
        let jac_phi = jac_cos * e.phi_jacobian_factor();
        assert!((jac_phi[3] - 1.0).abs() < 1e-6, "{}", jac_phi[3]);
    }
}

#[test]
fn near_vertical_eq7_flips_sign_across_the_vertical() {
    let (ep, jp) = near_vertical(1e-4);
    let (em, jm) = near_vertical(-1e-4);
    assert!((ep.phi - em.phi).abs() < 1e-12, "phi is |q4|: symmetric");
    let dphi_plus = jp[3] * ep.phi_jacobian_factor();
    let dphi_minus = jm[3] * em.phi_jacobian_factor();
    assert!((dphi_plus - 1.0).abs() < 1e-6 && (dphi_minus + 1.0).abs() < 1e-6);
}

#[test]
fn at_and_below_the_clamp_the_phi_jacobian_is_finite_and_fades_to_zero() {
    for eps in [0.0, 1e-9, 1e-8] {
        let (e, jac_cos) = near_vertical(eps);
        assert!(e.phi.is_finite() && e.phi < 1e-7);
        assert!(e.phi_jacobian_factor().is_finite());
        assert!(e.phi_jacobian_factor() >= -1.0 / SIN_PHI_MIN);
        let jac_phi = &jac_cos * e.phi_jacobian_factor();
        assert!(jac_phi.iter().all(|v| v.is_finite()));
        // the product is sin(phi) / SIN_PHI_MIN of its true size
        assert!(
            jac_phi[3].abs() <= eps / SIN_PHI_MIN + 1e-9,
            "{}",
            jac_phi[3]
        );
    }
}
