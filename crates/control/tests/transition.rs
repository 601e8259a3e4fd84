//! A forced reordering: a ball appears beside the elbow at t = 0.5 s, so the on-danger policy
//! inserts the elbow's collision task. With `transition = 0` (the report's instant switch) the
//! command steps; with the blend it stays continuous. No acceleration limit here, so the blend
//! alone is what keeps it continuous.

mod common;

use common::{Q0, Spheres, lwr4, seed_circle};
use control::{ControllerConfig, LimitsSpec, Policy};

/// The largest one-tick change of the command, max_j |u_t - u_{t-1}|, in the 0.3 s after the
/// ball appears and over the smooth 0.3 s before it, and whether the order changed.
fn steps(transition: f64) -> (f64, f64, bool) {
    let config = ControllerConfig {
        policy: Policy::OnDanger,
        limits: LimitsSpec::none(),
        transition,
        ..ControllerConfig::default()
    };
    let mut previous: Option<Vec<f64>> = None;
    let (mut after, mut before, mut changed) = (0.0_f64, 0.0_f64, false);
    let mut t = 0.0;
    common::closed_loop(
        config,
        seed_circle(&lwr4(), &Q0),
        &mut |time| {
            t = time;
            if time < 0.5 {
                Spheres::one([-0.6, -0.6, 0.2], 0.04)
            } else {
                Spheres::one([0.4226, 0.0512, 0.5664], 0.04)
            }
        },
        0.8,
        |record, _q| {
            let u = record.qdot_cmd.as_slice();
            if let Some(p) = &previous {
                let step = u
                    .iter()
                    .zip(p)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                if record.t >= 0.5 {
                    after = after.max(step);
                } else if record.t > 0.2 {
                    before = before.max(step);
                }
            }
            changed |= record.order_changed && record.t >= 0.5;
            previous = Some(u.to_vec());
        },
    );
    (after, before, changed)
}

#[test]
fn the_command_is_continuous_across_a_forced_reordering() {
    let (instant, smooth_instant, changed_instant) = steps(0.0);
    let (blended, smooth_blended, changed_blended) = steps(0.1);
    eprintln!(
        "largest one-tick change after the insertion: instant {instant:.4} rad/s, blended {blended:.4} rad/s (before it: {smooth_instant:.4}, {smooth_blended:.4})"
    );
    assert!(
        changed_instant && changed_blended,
        "the order did not change"
    );
    // The instant switch steps by far more than the smooth motion does in a tick.
    assert!(
        instant > 20.0 * smooth_instant,
        "instant {instant}, smooth {smooth_instant}"
    );
    // The blend keeps the tick-to-tick change within a few times that of the smooth motion.
    assert!(
        blended < 0.1 * instant,
        "blended {blended}, instant {instant}"
    );
}

/// Without acceleration or jerk limits there is nothing to split the change of the command
/// for: a tick with no saturated joint and no blend sends the solver's solution bit for bit
/// (the top task's share is not taken out and put back, which rounds).
#[test]
fn without_acceleration_limits_an_unsaturated_tick_sends_the_solution_unchanged() {
    let config = ControllerConfig {
        policy: Policy::OnDanger,
        limits: LimitsSpec::none(),
        transition: 0.0,
        ..ControllerConfig::default()
    };
    let mut checked = 0;
    common::closed_loop(
        config,
        seed_circle(&lwr4(), &Q0),
        &mut |_| Spheres::one([-0.6, -0.6, 0.2], 0.04),
        2.0,
        |record, _q| {
            if !record.saturated.iter().any(|&s| s) && record.velocity_scale == 1.0 {
                assert_eq!(record.qdot_cmd, record.qdot_solver, "t = {}", record.t);
                checked += 1;
            }
        },
    );
    assert!(checked > 1000, "{checked} unsaturated ticks");
}
