//! The cargo examples of `examples/` (run by `.ci/run` with `cargo run --example`), checked here
//! against properties derived apart from the code under test: F and x of the priority stack by
//! hand, the closed loop's tracking and clearance against the bounds.

#[allow(dead_code)]
#[path = "../examples/priority_stack.rs"]
mod priority_stack;

#[allow(dead_code)]
#[path = "../examples/pose_loop.rs"]
mod pose_loop;

#[allow(dead_code)]
#[path = "../examples/streamed_target.rs"]
mod streamed_target;

use priority::TaskState;

/// Rows a1 = [1 1 0 0], a2 = [0 0 1 -1], a3 = 2 a1 + a2: the TPM's F has the dependency
/// coefficients (2, 1) left of a zero diagonal in task 3's row and the identity above; x is the
/// minimum-norm solution of the two higher tasks, x = (1/2, 1/2, 1, -1), and leaves task 3 a
/// residual of |4 - 10| = 6.
#[test]
fn priority_stack_prints_the_f_and_x_worked_out_by_hand() {
    let o = priority_stack::run().unwrap();
    let f = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 1.0, 0.0]];
    for (i, row) in f.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert!((o.f[(i, j)] - v).abs() < 1e-12, "F = {}", o.f);
        }
    }
    for (x, want) in o.x.iter().zip([0.5, 0.5, 1.0, -1.0]) {
        assert!((x - want).abs() < 1e-12, "x = {:?}", o.x);
    }
    for (a, b) in o.x.iter().zip(&o.x_ss) {
        assert!(
            (a - b).abs() < 1e-12,
            "TPM {:?} against SS {:?}",
            o.x,
            o.x_ss
        );
    }
    assert_eq!(
        o.states,
        [
            TaskState::Independent,
            TaskState::Independent,
            TaskState::Dependent
        ]
    );
    assert!((o.residuals[2] - 6.0).abs() < 1e-12 && o.residuals[0].abs() < 1e-12);
}

/// The bounds for a pose task on the LWR4 circle (1 mm, 1 degree), beside obstacles it
/// must keep out of the critical distance D = 0.1 m while their collision tasks are in the
/// stack.
#[test]
fn pose_loop_tracks_the_pose_and_keeps_clear_of_the_obstacles() {
    let o = pose_loop::run().unwrap();
    assert!(o.max_position_error < 1e-3, "{o:?}");
    assert!(o.max_orientation_error.to_degrees() < 1.0, "{o:?}");
    assert!(o.min_distance > 0.1, "{o:?}");
    assert!(
        o.collision_ticks > o.ticks / 2,
        "the obstacles never mattered: {o:?}"
    );
}

/// The end-effector follows the target streamed each tick to well under a millimetre, while
/// the target itself moves centimetres.
#[test]
fn streamed_target_is_followed() {
    let o = streamed_target::run().unwrap();
    assert!(o.target_excursion > 0.03, "{o:?}");
    assert!(o.max_error_after_1s < 1e-3, "{o:?}");
    assert!(o.final_error < 1e-3, "{o:?}");
}
