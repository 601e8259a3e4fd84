//! The controller in the report's own setting: a kinematic closed loop q += q_dot dt.

mod common;

use common::{Q0, Spheres, closed_loop, lwr4, point_at, seed_circle};
use control::{ControllerConfig, ElevationMode, Policy, Region, TaskKind, Trajectory};

fn config(policy: Policy) -> ControllerConfig {
    ControllerConfig {
        policy,
        ..ControllerConfig::default()
    }
}

/// No obstacle: after the transient the end-effector stays on the circle within 1 mm, and
/// the elevation of the forearm axis converges to 0.
#[test]
fn tracks_the_circle_and_levels_the_axis_without_obstacles() {
    let chain = lwr4();
    let path = seed_circle(&chain, &Q0);
    let mut worst_after_transient = 0.0_f64;
    let mut final_phi = f64::NAN;
    let mut phi0 = f64::NAN;
    closed_loop(
        config(Policy::Always),
        path,
        &mut |_| Spheres::default(),
        9.0,
        |r, _| {
            if phi0.is_nan() {
                phi0 = r.elevation;
            }
            if r.t > 1.5 {
                worst_after_transient = worst_after_transient.max(r.tasks[0].error);
            }
            final_phi = r.elevation;
        },
    );
    assert!(
        phi0 > 0.1,
        "the test must start away from vertical (phi0 = {phi0})"
    );
    assert!(
        worst_after_transient < 1e-3,
        "end-effector error {worst_after_transient} m after the transient"
    );
    assert!(final_phi < 1e-2, "elevation {final_phi} rad at the end");
}

/// DESIGN.md: eq. (8) taken with the error in phi drives the axis away from vertical, while
/// the consistent pairs converge (end-effector held still, so only the elevation moves).
#[test]
fn literal_eq8_reading_diverges_and_the_consistent_pairs_converge() {
    let chain = lwr4();
    let hold = Trajectory::Hold {
        at: point_at(&chain, "flange", [0.0; 3], &Q0),
    };
    let run = |mode| {
        let mut phis = Vec::new();
        let cfg = ControllerConfig {
            elevation_mode: mode,
            ..config(Policy::OnDanger)
        };
        closed_loop(cfg, hold, &mut |_| Spheres::default(), 4.0, |r, _| {
            phis.push(r.elevation)
        });
        (phis[0], *phis.last().unwrap())
    };
    let (start, literal) = run(ElevationMode::Literal);
    let (_, phi) = run(ElevationMode::Phi);
    let (_, cos_phi) = run(ElevationMode::CosPhi);
    assert!(
        literal > start + 0.5,
        "literal reading: phi {start} -> {literal}, expected to diverge"
    );
    assert!(phi < 0.1 * start, "phi pair: {start} -> {phi}");
    assert!(cos_phi < start, "cos-phi pair: {start} -> {cos_phi}");
}
