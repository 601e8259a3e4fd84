//! A scene file as `tpm run` takes it: parsed and checked (`Scene::parse`), made ready against
//! the seed robot (`Prepared::new`: URDF, chain, q0, links, trajectory, obstacles,
//! controller), then run for a few physics steps under the scene's own physics. Promise: an
//! error located in the file or a run, never a panic, a hang or an unbounded allocation.
//!
//! The scene's `robot` is replaced by `robots/lwr4.urdf`: a mutated path would fuzz the file
//! system, and a robot with meshes costs milliseconds an input (the `urdf` target covers
//! robots).
#![no_main]

use libfuzzer_sys::fuzz_target;
use sim::{Prepared, RunOptions, Scene};
use std::path::{Path, PathBuf};
use std::sync::LazyLock;
use std::sync::atomic::AtomicBool;

/// Physics steps run per input: enough for the first controller ticks, few enough that an
/// input costs about a millisecond.
const MAX_STEPS: u64 = 20;

static REPO: LazyLock<PathBuf> =
    LazyLock::new(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(mut scene) = Scene::parse(&REPO.join("scenes/fuzz.toml"), text) else {
        return;
    };
    scene.robot_path = REPO.join("robots/lwr4.urdf");
    scene.package_dirs.clear();
    let options = RunOptions {
        record: false,
        ..RunOptions::default()
    };
    let Ok(mut prepared) = Prepared::new(scene, &options) else {
        return;
    };
    let steps = (prepared.duration / prepared.scene.dt).round().min(MAX_STEPS as f64);
    prepared.duration = steps.max(1.0) * prepared.scene.dt;
    let stop = AtomicBool::new(false);
    let mut ticks = 0u64;
    let mut sink = |_: &control::TickFrame| ticks += 1;
    if let Ok(summary) = sim::run(&mut prepared, &stop, &mut |_, _| {}, &mut sink) {
        assert!(summary.non_finite().is_none(), "a finite summary after Ok");
        assert!(ticks >= 1, "a run of at least one step ticks the controller once");
    }
});
