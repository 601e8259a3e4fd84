//! The recorder does not allocate per tick once warm: its messages and batches are reused.
//! Inline (`background: false`) this thread's count is the whole recorder's, and what remains
//! is the `mcap` writer's, per chunk (about 1 MiB of messages, ~350 ticks here): its
//! per-channel message indexes grow by doubling, about 90 allocations per chunk. With the
//! writer thread, the caller's thread only copies each tick's numbers into the batches' slots:
//! it allocates when a slot is first filled, never again.
//! Its own binary: the counting allocator is global (it counts the calling thread's only).

use alloc_count::allocations_in;
use control::ObstacleShape;
use control::{Controller, ControllerConfig};
use fixtures::{Field, Obstacle};
use kinematics::Chain;
use nalgebra::{Isometry3, Vector3};
use record::{ObstacleGeometry, RecordOptions, Recorder, RecordingSetup, TickFrame};
use std::path::Path;
use std::sync::Mutex;

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

use fixtures::Q0;
const DT: f64 = 0.001;
const TICKS: usize = 3000;

/// Ticks whose `log_tick` allocated after the first ten, and their allocations, recording
/// `TICKS` ticks inline or on the writer thread; the chunks written.
fn allocations_of_a_run(background: bool) -> (usize, usize, u32) {
    // The count is global: one run at a time.
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let urdf_path = fixtures::lwr4_path();
    let urdf_text = std::fs::read_to_string(urdf_path).unwrap();
    let robot = kinematics::parse_urdf(&urdf_text).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let trajectory = fixtures::level_circle(&chain, &Q0, 3.0);
    let config = ControllerConfig {
        dt: DT,
        ..Default::default()
    };
    let mut controller = Controller::new(chain.clone(), config, trajectory.clone()).unwrap();
    let ball = Obstacle {
        name: "ball".into(),
        shape: ObstacleShape::Ball { radius: 0.04 },
        pose: Isometry3::translation(0.48, 0.06, 0.63),
        velocity: Vector3::zeros(),
    };
    let specs = vec![ObstacleGeometry {
        name: ball.name.clone(),
        shape: ball.shape.clone(),
    }];
    let set = Field::new(vec![ball]);
    let poses: Vec<Isometry3<f64>> = vec![set.pose(0)];
    let path = trajectory.polyline(64);
    let setup = RecordingSetup {
        robot: &robot,
        urdf_text: &urdf_text,
        chain: &chain,
        obstacles: &specs,
        path: &path,
        critical: 0.1,
        dangerous: 0.2,
        scene_text: "",
        metadata: &[],
        start_offset_ns: 1_767_225_600_000_000_000,
    };
    let out =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("record-alloc-{background}.mcap"));
    let options = RecordOptions {
        background,
        ..Default::default()
    };
    let mut recorder = Recorder::create_with(&out, &setup, &options).unwrap();
    let mut q = Q0.to_vec();
    let mut qdot = vec![0.0; 7];
    let mut allocating_ticks = 0;
    let mut allocations = 0;
    for k in 0..TICKS {
        let t = k as f64 * DT;
        controller.step(t, &q, &set).unwrap();
        for (v, c) in qdot.iter_mut().zip(controller.record().qdot_cmd.iter()) {
            *v = *c;
        }
        let n = allocations_in(|| {
            recorder
                .log_tick(&TickFrame {
                    t,
                    q: &q,
                    qdot_measured: &qdot,
                    qdot_applied: &qdot,
                    kinematics: controller.kinematics(),
                    obstacle_poses: &poses,
                    record: controller.record(),
                })
                .unwrap()
        });
        if k >= 10 && n > 0 {
            allocating_ticks += 1;
            allocations += n;
        }
        for (qi, v) in q.iter_mut().zip(&qdot) {
            *qi += v * DT;
        }
    }
    let stats = recorder.finish().unwrap();
    (allocating_ticks, allocations, stats.chunks)
}

#[test]
fn log_tick_allocates_per_chunk_not_per_tick() {
    let (allocating_ticks, allocations, chunks) = allocations_of_a_run(false);
    assert!(chunks >= 3, "{chunks} chunks: the run is too short");
    // One allocation per tick would be 2990; the bound is per chunk.
    assert!(
        allocations <= 128 * chunks as usize && allocating_ticks < TICKS / 10,
        "{allocating_ticks} of {TICKS} ticks allocated ({allocations} allocations), {chunks} chunks"
    );
}

/// On the writer thread: at most 10 batches of 16 ticks exist, each slot allocates its storage
/// (14 vectors) when first filled, whenever the writer thread lags enough for a new batch to
/// be made; nothing else allocates on the caller's thread.
#[test]
fn log_tick_on_the_writer_thread_allocates_only_for_new_slots() {
    let (allocating_ticks, allocations, _) = allocations_of_a_run(true);
    let slots = 10 * 16;
    assert!(
        allocating_ticks <= slots && allocations <= 16 * slots,
        "{allocating_ticks} of {TICKS} ticks allocated ({allocations} allocations)"
    );
}
