//! `tpm check-limits`, end to end: a short run's command stream against its own limits, a
//! generous and a tight limits file, and bad input. The peaks are cross-checked against the
//! run's own summary (an independent route: accumulated by `tpm run` tick by tick).

use serde_json::Value;
use std::path::PathBuf;

mod common;
use common::{json, tpm};

fn tmp(name: &str) -> PathBuf {
    common::tmp("check_limits_cli", name)
}

#[test]
fn a_run_is_checked_against_its_limits() {
    let log = tmp("far.mcap");
    let summary = tmp("far.json");
    let out = tpm(&[
        "run",
        "scenes/far.toml",
        "--duration",
        "0.3",
        "--out",
        log.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();

    // Against the log's own scene (URDF + LWR4 defaults).
    let out = tpm(&["check-limits", log.to_str().unwrap(), "--json"]);
    let own = json(&out);
    assert_eq!(own["ticks"], 300);
    let joints = own["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 7);
    for (j, rate) in joints
        .iter()
        .zip(summary["joint_rates"].as_array().unwrap())
    {
        let (a, b) = (j["qdot"].as_f64().unwrap(), rate["peak"].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-12 * b.max(1.0), "{} vs {}", a, b);
        assert_eq!(j["velocity"], rate["limit"]);
        assert!(j["acceleration"].as_f64().unwrap() >= 10.0);
    }
    let accepted = own["accepted"].as_bool().unwrap();
    assert_eq!(out.status.code(), Some(if accepted { 0 } else { 1 }));

    // The first tick's step from rest is its acceleration: |u_0| / h.
    let first = own["first_tick_step"].as_f64().unwrap();
    let peak0 = joints
        .iter()
        .map(|j| j["qddot"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(peak0 >= first / 0.001 * (1.0 - 1e-9));

    // A generous limits file accepts, a tight one rejects (exit 1).
    let generous = tmp("generous.toml");
    std::fs::write(
        &generous,
        "acceleration = [1e9, 1e9, 1e9, 1e9, 1e9, 1e9, 1e9]\n",
    )
    .unwrap();
    let out = tpm(&[
        "check-limits",
        log.to_str().unwrap(),
        "--limits",
        generous.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("accepted"));
    let tight = tmp("tight.toml");
    std::fs::write(
        &tight,
        "velocity = [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]\n",
    )
    .unwrap();
    let out = tpm(&[
        "check-limits",
        log.to_str().unwrap(),
        "--limits",
        tight.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("REJECTED"));

    // Bad input: exit 2 and a message naming the file.
    let short = tmp("short.toml");
    std::fs::write(&short, "\njerk = [1.0, 2.0]\n").unwrap();
    let out = tpm(&[
        "check-limits",
        log.to_str().unwrap(),
        "--limits",
        short.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("short.toml") && err.contains("jerk has 2 values"),
        "{err}"
    );
    let negative = tmp("negative.toml");
    std::fs::write(&negative, "\n\nacceleration = [1, 1, 1, -1, 1, 1, 1]\n").unwrap();
    let out = tpm(&[
        "check-limits",
        log.to_str().unwrap(),
        "--limits",
        negative.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("negative.toml:3:1") && err.contains("acceleration[3]"),
        "{err}"
    );
    let out = tpm(&["check-limits", "Cargo.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("Cargo.toml"));
}

/// Logs damaged as the recover fuzz target found them (fuzz/seeds/recover/crash-*): the `mcap`
/// reader panicked on an attachment shorter than its header (exit 101); each is now an error
/// line naming the file, exit 2.
#[test]
fn a_damaged_log_is_an_error_not_a_panic() {
    let mut damaged = 0;
    for path in fixtures::fuzz_crashes("recover") {
        let out = tpm(&["check-limits", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {err}", path.display());
        assert!(
            err.starts_with("error: ") && err.lines().count() == 1,
            "{err}"
        );
        assert!(err.contains(path.to_str().unwrap()), "{err}");
        damaged += 1;
    }
    assert!(damaged >= 4);
}
