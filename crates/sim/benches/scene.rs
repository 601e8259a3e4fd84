//! One simulation tick (controller step plus physics step), the tick stage by stage
//! (controller, Rapier step, recording into an MCAP log: each bench times its stage of whole
//! ticks, as `tpm run`'s summary does) and a whole 10 s scene, on the near scene:
//! `cargo bench -p tpm-sim --bench scene`.

use criterion::{Criterion, criterion_group, criterion_main};
use sim::{PhysicsConfig, PhysicsMode, PhysicsWorld, Prepared, RunOptions, Scene};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

fn prepared(physics: PhysicsMode) -> Prepared {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/near.toml");
    let scene = Scene::load(&path).unwrap();
    let options = RunOptions {
        physics: Some(physics),
        duration: Some(10.0),
        record: false,
        ..RunOptions::default()
    };
    Prepared::new(scene, &options).unwrap()
}

fn tick(c: &mut Criterion) {
    let mut p = prepared(PhysicsMode::Rapier);
    let scene = p.scene.clone();
    let obstacles = sim::ObstacleSet::new(&scene.obstacles);
    let cfg = PhysicsConfig {
        dt: scene.dt,
        ..PhysicsConfig::default()
    };
    let mut world = PhysicsWorld::new(
        &p.robot,
        p.controller.chain(),
        &scene.q0,
        &scene.obstacles,
        &cfg,
    )
    .unwrap();
    let mut q = scene.q0.clone();
    let mut cmd = vec![0.0; q.len()];
    let mut t = 0.0;
    c.bench_function("sim_tick/near_controller_plus_rapier_step", |b| {
        b.iter(|| {
            world.joint_positions(&mut q);
            let r = p.controller.step(t, &q, &obstacles).unwrap();
            cmd.copy_from_slice(r.qdot_cmd.as_slice());
            world.step(black_box(&cmd));
            t += scene.dt;
        })
    });
}

/// The near scene's ticks as `sim::run` makes them, with the log written to a temporary file.
struct Ticks {
    p: Prepared,
    obstacles: sim::ObstacleSet,
    world: PhysicsWorld,
    recorder: Option<record::Recorder>,
    poses: Vec<nalgebra::Isometry3<f64>>,
    q: Vec<f64>,
    qdot: Vec<f64>,
    cmd: Vec<f64>,
    step: usize,
    log: PathBuf,
}

impl Ticks {
    /// The ticks from t = 0, logged to the temporary file numbered `generation`.
    fn new(generation: usize) -> Ticks {
        let log = std::env::temp_dir().join(format!(
            "tpm-bench-stages-{}-{generation}.mcap",
            std::process::id()
        ));
        let p = prepared(PhysicsMode::Rapier);
        let scene = &p.scene;
        let cfg = PhysicsConfig {
            dt: scene.dt,
            ..PhysicsConfig::default()
        };
        let world = PhysicsWorld::new(
            &p.robot,
            p.controller.chain(),
            &scene.q0,
            &scene.obstacles,
            &cfg,
        )
        .unwrap();
        let geometry: Vec<record::ObstacleGeometry> = scene
            .obstacles
            .iter()
            .map(|o| record::ObstacleGeometry {
                name: o.name.clone(),
                shape: o.shape.clone(),
            })
            .collect();
        let path = p.trajectory().polyline(200);
        let c = p.controller.config();
        let recorder = record::Recorder::create(
            &log,
            &record::RecordingSetup {
                robot: &p.robot,
                urdf_text: &p.urdf_text,
                chain: p.controller.chain(),
                obstacles: &geometry,
                path: &path,
                critical: c.critical,
                dangerous: c.dangerous,
                scene_text: &scene.text,
                metadata: &[],
                start_offset_ns: sim::START_OFFSET_NS,
            },
        )
        .unwrap();
        let n = scene.q0.len();
        Ticks {
            obstacles: sim::ObstacleSet::new(&scene.obstacles),
            poses: vec![nalgebra::Isometry3::identity(); scene.obstacles.len()],
            q: scene.q0.clone(),
            qdot: vec![0.0; n],
            cmd: vec![0.0; n],
            world,
            recorder: Some(recorder),
            p,
            step: 0,
            log,
        }
    }

    /// One tick; the time of each stage (controller, physics, recording) is added to `spent`.
    fn tick(&mut self, spent: &mut [Duration; 3]) {
        let t = self.step as f64 * self.p.scene.dt;
        self.world.joint_positions(&mut self.q);
        self.world.joint_velocities(&mut self.qdot);
        self.obstacles.set_time(t);
        let t0 = Instant::now();
        let record = self.p.controller.step(t, &self.q, &self.obstacles).unwrap();
        let t1 = Instant::now();
        self.cmd.copy_from_slice(record.qdot_cmd.as_slice());
        for (i, pose) in self.poses.iter_mut().enumerate() {
            *pose = self.obstacles.pose(i);
        }
        let frame = sim::TickFrame {
            t,
            q: &self.q,
            qdot_measured: &self.qdot,
            qdot_applied: &self.cmd,
            kinematics: self.p.controller.kinematics(),
            obstacle_poses: &self.poses,
            record: self.p.controller.record(),
        };
        let t2 = Instant::now();
        self.recorder.as_mut().unwrap().log_tick(&frame).unwrap();
        let t3 = Instant::now();
        self.world.step(black_box(&self.cmd));
        let t4 = Instant::now();
        spent[0] += t1 - t0;
        spent[1] += t4 - t3;
        spent[2] += t3 - t2;
        self.step += 1;
    }
}

impl Drop for Ticks {
    fn drop(&mut self) {
        if let Some(r) = self.recorder.take() {
            r.finish().unwrap();
        }
        std::fs::remove_file(&self.log).ok();
    }
}

fn stages(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim_tick_stages");
    let mut generation = 0;
    let mut ticks = Ticks::new(generation);
    for (k, name) in ["near_controller", "near_rapier_step", "near_recording"]
        .into_iter()
        .enumerate()
    {
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut spent = [Duration::ZERO; 3];
                for _ in 0..iters {
                    // The scene's 9 s, then again from q0 (the log restarts, off the clock).
                    if ticks.step == 9000 {
                        generation += 1;
                        ticks = Ticks::new(generation);
                    }
                    ticks.tick(&mut spent);
                }
                spent[k]
            })
        });
    }
    group.finish();
}

fn whole_scene(c: &mut Criterion) {
    let mut group = c.benchmark_group("scene_10s");
    group.sample_size(10);
    for (name, physics) in [
        ("near_rapier_no_log", PhysicsMode::Rapier),
        ("near_none_no_log", PhysicsMode::None),
    ] {
        group.bench_function(name, |b| {
            b.iter_with_setup(
                || prepared(physics),
                |mut p| {
                    let stop = AtomicBool::new(false);
                    let s = sim::run(&mut p, &stop, &mut |_, _| {}, &mut |_: &sim::TickFrame| {})
                        .unwrap();
                    black_box(s.ticks)
                },
            )
        });
    }
    group.finish();
}

criterion_group!(benches, tick, stages, whole_scene);
criterion_main!(benches);
