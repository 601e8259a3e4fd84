//! The control tick with whole-arm distances (one point per LWR4 link, parry shape-shape
//! queries against three balls) against the seed scenes' point set on the same states, and
//! 10 s of the near scene with the whole-arm points on the Rapier arm:
//! `cargo bench -p tpm-sim --bench whole_arm`.

use control::{ControlPointSpec, Controller, ControllerConfig, Policy};
use criterion::{Criterion, criterion_group, criterion_main};
use kinematics::{Chain, load_urdf};
use sim::{
    ArmGeometry, ObstacleSet, ObstacleShape, ObstacleSpec, PhysicsMode, Prepared, RunOptions,
    Scene, whole_arm_points,
};
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn ball(name: &str, at: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec::fixed(name, ObstacleShape::Ball { radius: 0.04 }, at)
}

fn control_tick(c: &mut Criterion) {
    let robot = load_urdf(&fixtures::lwr4_path()).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let arm = ArmGeometry::new(&robot, &chain).unwrap();
    // The near, on-path and far balls of the seed scenes.
    let specs = [
        ball("near", [0.3825, -0.0238, 0.4664]),
        ball("path", [0.2103, 0.1549, 0.8256]),
        ball("far", [-0.6, -0.6, 0.2]),
    ];
    let set = ObstacleSet::new(&specs).with_arm(arm.clone());
    let seed_points = vec![
        ControlPointSpec::point("elbow", "link_4", [0.0; 3]),
        ControlPointSpec::point("upper_arm", "link_3", [0.0, 0.0, 0.2]),
        ControlPointSpec::segment("forearm", "link_5", [0.0, 0.0, 0.08], [0.0, 0.0, 0.39]),
    ];
    let mut group = c.benchmark_group("control_tick");
    for policy in [Policy::Always, Policy::OnDanger] {
        for (set_name, points) in [
            ("whole_arm_7_links", whole_arm_points(&chain, &arm)),
            ("seed_points", seed_points.clone()),
        ] {
            let config = ControllerConfig {
                control_points: points,
                policy,
                ..ControllerConfig::default()
            };
            let trajectory = fixtures::seed_circle(&chain, &fixtures::Q0);
            let mut ctl = Controller::new(chain.clone(), config, trajectory).unwrap();
            let mut q = fixtures::Q0.to_vec();
            let mut k = 0usize;
            let name = format!("{set_name}_three_balls_{policy}");
            group.bench_function(name, |b| {
                b.iter(|| {
                    // Along the circle, following its own command; restarted every 9 s.
                    if k == 9000 {
                        k = 0;
                        q.copy_from_slice(&fixtures::Q0);
                    }
                    let r = ctl.step(k as f64 * 1e-3, &q, &set).unwrap();
                    for (qj, v) in q.iter_mut().zip(r.qdot_cmd.iter()) {
                        *qj += v * 1e-3;
                    }
                    k += 1;
                })
            });
        }
    }
    group.finish();
}

fn near_scene_whole_arm(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/near.toml");
    let mut group = c.benchmark_group("scene_10s");
    group.sample_size(10);
    group.bench_function("near_whole_arm_rapier_no_log", |b| {
        b.iter_with_setup(
            || {
                let mut scene = Scene::load(&path).unwrap();
                scene.whole_arm_points = true;
                let options = RunOptions {
                    physics: Some(PhysicsMode::Rapier),
                    duration: Some(10.0),
                    record: false,
                    ..RunOptions::default()
                };
                Prepared::new(scene, &options).unwrap()
            },
            |mut p| {
                sim::run(
                    &mut p,
                    &AtomicBool::new(false),
                    &mut |_, _| {},
                    &mut |_: &sim::TickFrame| {},
                )
                .unwrap()
            },
        )
    });
    group.finish();
}

criterion_group!(benches, control_tick, near_scene_whole_arm);
criterion_main!(benches);
