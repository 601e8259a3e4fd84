//! The run loop's per-stage timing: it allocates nothing per tick (a run of twice the ticks
//! allocates exactly as often), and its figures add up: every stage counted once per call, the
//! stages and the rest sum to the loop's wall time.

use alloc_count::allocations_in as allocations;
use sim::{PhysicsMode, Prepared, RunOptions, Scene, Summary, TickFrame};
use std::path::Path;
use std::sync::atomic::AtomicBool;

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

fn prepared(physics: PhysicsMode, duration: f64) -> Prepared {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/near.toml");
    let options = RunOptions {
        physics: Some(physics),
        duration: Some(duration),
        record: false,
        ..RunOptions::default()
    };
    Prepared::new(Scene::load(&path).unwrap(), &options).unwrap()
}

/// Runs `p` with a sink that counts its calls; the run's allocations (when `count`: the
/// counter is global, so only one test may count at a time) and summary.
fn counted_run(p: &mut Prepared, sink_calls: &mut u64, count: bool) -> (usize, Summary) {
    let stop = AtomicBool::new(false);
    let mut summary = None;
    let mut run = || {
        let mut sink = |_: &TickFrame| *sink_calls += 1;
        summary = Some(sim::run(p, &stop, &mut |_, _| {}, &mut sink).unwrap());
    };
    let n = if count {
        allocations(run)
    } else {
        run();
        0
    };
    (n, summary.unwrap())
}

#[test]
fn stage_timing_allocates_nothing_per_tick() {
    // Exact integration: Rapier's own step allocates (tests/physics_alloc.rs).
    let (mut short, mut long) = (
        prepared(PhysicsMode::None, 0.5),
        prepared(PhysicsMode::None, 1.0),
    );
    let mut calls = 0;
    let (a, s_short) = counted_run(&mut short, &mut calls, true);
    let (b, s_long) = counted_run(&mut long, &mut calls, true);
    assert_eq!((s_short.ticks, s_long.ticks), (500, 1000));
    assert_eq!(
        a,
        b,
        "500 more ticks allocated {} more times",
        b as i64 - a as i64
    );
}

#[test]
fn every_stage_is_counted_and_the_stages_add_up_to_the_wall_time() {
    let mut p = prepared(PhysicsMode::Rapier, 0.3);
    let divider = u64::from(p.scene.control_divider);
    let mut sink_calls = 0;
    let (_, s) = counted_run(&mut p, &mut sink_calls, false);
    let st = &s.stages;
    assert_eq!(st.controller.calls, s.ticks);
    assert_eq!(st.recording.calls, sink_calls);
    assert_eq!(st.recording.calls, s.ticks);
    assert_eq!(st.physics.calls, s.ticks * divider);
    assert_eq!(s.controller_time_median_us, st.controller.median_us);
    for t in [&st.controller, &st.physics, &st.recording] {
        assert!(t.total_s > 0.0 && t.median_us > 0.0, "{t:?}");
        // The median call cannot exceed the mean by more than the calls below it allow.
        assert!(
            t.median_us * 1e-6 <= 2.0 * t.total_s / t.calls as f64 * 1.012,
            "{t:?}"
        );
        assert!((t.share - t.total_s / s.wall_time).abs() < 1e-12);
    }
    let sum = st.controller.total_s + st.physics.total_s + st.recording.total_s + st.rest_s;
    assert!(
        (sum - s.wall_time).abs() < 1e-9,
        "{sum} against {}",
        s.wall_time
    );
    let shares = st.controller.share + st.physics.share + st.recording.share + st.rest_share;
    assert!((shares - 1.0).abs() < 1e-9, "{shares}");
    let table = s.table();
    for stage in ["controller", "physics", "recording", "rest"] {
        assert!(
            table.lines().any(|l| l.starts_with(stage)),
            "no `{stage}` row in\n{table}"
        );
    }
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["stages"]["physics"]["calls"], st.physics.calls);
}
