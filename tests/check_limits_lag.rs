//! `tpm check-limits` on the physics arm's lag: an LWR4 whose second joint is rated half the
//! torque holding it at q0 takes (as in tests/robots.rs) sags behind its command; check-limits
//! compares the command it integrates with the measured positions of `/joint_states` and says
//! so. The lag is cross-checked against the run's own summary (`joint_rates[].lag_max`,
//! `physics_lag`: the physics arm's motor target against its positions, accumulated by
//! `tpm run` tick by tick). A seed scene has no lag line; a log without `/joint_states` gives
//! the table it gave before.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{json, tpm};

fn tmp(name: &str) -> PathBuf {
    common::tmp("check_limits_lag", name)
}

/// The LWR4 with `joint_2` rated half the torque holding it at `q0` takes.
fn weak_lwr4(q0: &[f64]) -> PathBuf {
    let path = tmp("lwr4_weak.urdf");
    std::fs::write(&path, common::weak_lwr4(q0).weak).unwrap();
    path
}

/// A scene of the LWR4 at `robot` on the Rapier arm for `duration` s.
fn scene(name: &str, robot: &Path, duration: f64) -> PathBuf {
    let path = tmp(&format!("{name}.toml"));
    let controller = r#"elevation_axis = "off""#;
    common::lwr4_scene(&path, robot, "", controller, duration, "rapier");
    path
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `scene` (with `extra` arguments) to a log and a summary; both paths' stem is `name`.
fn run(name: &str, scene: &str, extra: &[&str]) -> (PathBuf, Value) {
    let log = tmp(&format!("{name}.mcap"));
    let summary = tmp(&format!("{name}.json"));
    let mut args = vec![
        "run",
        scene,
        "--out",
        log.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
    ];
    args.extend(extra);
    let out = tpm(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    (log, summary)
}

/// check-limits' table and its JSON of `log`, with their exit codes.
fn check(log: &Path) -> ((String, Option<i32>), Value) {
    let table = tpm(&["check-limits", log.to_str().unwrap()]);
    let out = tpm(&["check-limits", log.to_str().unwrap(), "--json"]);
    assert_eq!(table.status.code(), out.status.code(), "{}", stdout(&table));
    ((stdout(&table), table.status.code()), json(&out))
}

/// Per joint whose integrated command stayed within its position limits (where the run's motor
/// target, clamped to them, is the same integral), check-limits' lag is the run's; the number
/// of such joints.
fn agrees_with_the_run(check: &Value, summary: &Value) -> usize {
    let rates = summary["joint_rates"].as_array().unwrap();
    let mut within = 0;
    for (j, rate) in check["joints"].as_array().unwrap().iter().zip(rates) {
        assert_eq!(j["joint"], rate["joint"]);
        let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {v}"));
        if f(j, "q_min") < f(j, "lower") || f(j, "q_max") > f(j, "upper") {
            continue;
        }
        within += 1;
        let (a, b) = (f(j, "lag_max"), f(rate, "lag_max"));
        assert!(
            (a - b).abs() <= 1e-9 * b.max(1e-3),
            "{}: {a} vs {b}",
            j["joint"]
        );
    }
    within
}

#[test]
fn a_weak_arm_lagging_its_command_is_said_with_the_lag_the_run_measured() {
    let q0 = common::Q0;
    let robot = weak_lwr4(&q0);

    // Half a second: the arm sags, the command stays within the limits; the lag is the run's.
    let short = scene("weak_short", &robot, 0.5);
    let (log, summary) = run("weak_short", short.to_str().unwrap(), &[]);
    let ((table, code), out) = check(&log);
    assert_eq!(agrees_with_the_run(&out, &summary), 7, "{out}");
    let worst = &summary["physics_lag"];
    assert_eq!(worst["joint"], "joint_2");
    let (max, time) = (
        worst["max"].as_f64().unwrap(),
        worst["time"].as_f64().unwrap(),
    );
    assert!(max > 0.05, "the weak arm lagged only {max} rad");
    let line = format!(
        "the arm lagged its command: up to {max:.3} rad (joint_2 at {time:.3} s) between the integrated command and /joint_states"
    );
    assert!(table.contains(&line), "no `{line}` in\n{table}");
    assert!(
        table.contains("the measured positions stayed within [lower, upper] on 7 of 7 joints"),
        "{table}"
    );
    assert_eq!(out["lagged"], true);
    assert_eq!(out["lag_threshold"], 1e-2);
    let at = out["joints"][1]["lag_time"].as_f64().unwrap();
    assert!((at - time).abs() < 1e-9, "{at} vs {time}");
    assert_eq!(code, Some(0), "{table}");

    // Three seconds: the command, integrated from the sagging arm, runs beyond joint_2's
    // limits and is rejected there; the measured positions stay at the limit.
    let long = scene("weak_long", &robot, 3.0);
    let (log, summary) = run("weak_long", long.to_str().unwrap(), &[]);
    let ((table, code), out) = check(&log);
    assert_eq!(code, Some(1), "{table}");
    assert!(agrees_with_the_run(&out, &summary) >= 6, "{out}");
    let joint_2 = &out["joints"][1];
    assert!(
        joint_2["violations"]["position"].as_u64().unwrap() > 0,
        "{joint_2}"
    );
    let (lower, upper) = (
        joint_2["lower"].as_f64().unwrap(),
        joint_2["upper"].as_f64().unwrap(),
    );
    let measured = [
        joint_2["measured_q_min"].as_f64().unwrap(),
        joint_2["measured_q_max"].as_f64().unwrap(),
    ];
    // Rapier's limit holds to a few mrad; the command goes tenths of a radian beyond.
    assert!(
        measured[0] > lower - 0.01 && measured[1] < upper + 0.01,
        "{joint_2}"
    );
    assert!(
        joint_2["q_max"].as_f64().unwrap() > upper + 0.1,
        "{joint_2}"
    );
    assert!(
        table.contains("arm lag                the arm lagged its command: up to"),
        "{table}"
    );
    assert!(
        table.contains("; the command up to") && table.contains("rad beyond (joint_2)"),
        "{table}"
    );
    let at = table.find("  joint_2: ticks beyond position").unwrap();
    let next = table[at..].lines().nth(1).unwrap();
    assert!(
        next.starts_with(&format!(
            "    measured {:.4} to {:.4} rad: ",
            measured[0], measured[1]
        )),
        "{next}"
    );

    // The same log without /joint_states: the table of before, no lag, no measured line.
    let bytes = std::fs::read(&log).unwrap();
    let bare = tmp("weak_long_bare.mcap");
    std::fs::write(&bare, fixtures::mcap_without_topic(&bytes, "/joint_states")).unwrap();
    let ((bare_table, bare_code), bare_out) = check(&bare);
    assert_eq!(bare_code, code);
    let expected: String = table
        .replace(log.to_str().unwrap(), bare.to_str().unwrap())
        .lines()
        .filter(|l| {
            !l.starts_with("arm lag") && !l.starts_with("                       the measured")
        })
        .filter(|l| !l.starts_with("    measured "))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(bare_table, expected);
    assert!(bare_out["lagged"].is_null(), "{bare_out}");
    for j in bare_out["joints"].as_array().unwrap() {
        assert!(
            j["lag_max"].is_null() && j["measured_q_min"].is_null(),
            "{j}"
        );
    }
}

#[test]
fn a_seed_scene_arm_follows_its_command_and_no_lag_is_said() {
    let (log, summary) = run("far", "scenes/far.toml", &["--duration", "0.5"]);
    let ((table, _), out) = check(&log);
    assert!(
        !table.contains("arm lag") && !table.contains("lagged"),
        "{table}"
    );
    assert!(!table.contains("measured"), "{table}");
    assert_eq!(out["lagged"], false);
    assert_eq!(agrees_with_the_run(&out, &summary), 7, "{out}");
    // Measured, not absent: the shipped arm follows to a few hundredths of a milliradian.
    for j in out["joints"].as_array().unwrap() {
        let lag = j["lag_max"].as_f64().unwrap();
        assert!(lag > 0.0 && lag < 1e-3, "{j}");
    }
}
