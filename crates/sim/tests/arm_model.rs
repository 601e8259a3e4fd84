//! A scene prepared on a physics arm built beforehand (`Prepared::with_model`, as a sweep
//! prepares its runs on its base scene's): it runs as the scene prepared alone does, and a
//! model built for another chain is refused instead of indexing the wrong bodies.

use sim::{ArmModel, PhysicsMode, Prepared, RunOptions, Scene, Summary};
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn scene() -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/near.toml")).unwrap()
}

fn options() -> RunOptions {
    RunOptions {
        physics: Some(PhysicsMode::Rapier),
        duration: Some(0.3),
        record: false,
        ..RunOptions::default()
    }
}

fn run(p: &mut Prepared) -> Summary {
    let stop = AtomicBool::new(false);
    let mut sink = |_: &sim::TickFrame| {};
    sim::run(p, &stop, &mut |_, _| {}, &mut sink).unwrap()
}

#[test]
fn a_scene_on_a_model_built_beforehand_runs_as_it_does_alone() {
    let mut alone = Prepared::new(scene(), &options()).unwrap();
    let model = ArmModel::new(&alone.robot, alone.controller.chain()).unwrap();
    let mut shared = Prepared::with_model(scene(), &options(), &model).unwrap();
    let (a, b) = (run(&mut alone), run(&mut shared));
    assert!(a.ticks > 0);
    assert_eq!(a.ticks, b.ticks);
    let bits = |s: &Summary| -> Vec<u64> {
        let tasks = s.tasks.iter().map(|t| t.error.max.to_bits());
        let rates = s.joint_rates.iter().map(|r| r.peak.to_bits());
        tasks.chain(rates).collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.physics_lag, b.physics_lag);
    assert_eq!(a.contacts, b.contacts);
}

#[test]
fn a_model_built_for_another_chain_is_refused() {
    let alone = Prepared::new(scene(), &options()).unwrap();
    let shorter = kinematics::Chain::from_robot(&alone.robot, "link_0", "link_5").unwrap();
    let model = ArmModel::new(&alone.robot, &shorter).unwrap();
    let err = Prepared::with_model(scene(), &options(), &model)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("built for the chain"), "{err}");
}
