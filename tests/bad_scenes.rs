//! A bad scene gets one clear error naming the file (and line, where there is one) and exit
//! code 2; never a panic.

use std::path::PathBuf;
use std::process::Command;

fn seed() -> String {
    let root = env!("CARGO_MANIFEST_DIR");
    std::fs::read_to_string(format!("{root}/scenes/near.toml"))
        .unwrap()
        .replace("../robots/lwr4.urdf", &format!("{root}/robots/lwr4.urdf"))
}

/// Writes `text` as a scene and runs `tpm run` on it; returns (exit code, stderr).
fn run_scene(name: &str, text: &str) -> (Option<i32>, String, PathBuf) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bad_scenes");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args([
            "run",
            path.to_str().unwrap(),
            "--no-log",
            "--physics",
            "none",
            "--duration",
            "0.01",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "{name}: panic: {stderr}");
    (out.status.code(), stderr, path)
}

/// Exit code 2, one `error:` line naming `file:line:` and containing `expected`.
fn assert_bad(name: &str, text: &str, line: Option<usize>, expected: &str) {
    let (code, stderr, path) = run_scene(name, text);
    assert_eq!(code, Some(2), "{name}: exit code {code:?}, stderr {stderr}");
    assert_eq!(
        stderr.lines().filter(|l| l.starts_with("error:")).count(),
        1,
        "{name}: {stderr}"
    );
    let place = match line {
        Some(l) => format!("{}:{l}:", path.display()),
        None => path.display().to_string(),
    };
    assert!(
        stderr.contains(&place),
        "{name}: expected {place} in {stderr}"
    );
    assert!(
        stderr.contains(expected),
        "{name}: expected `{expected}` in {stderr}"
    );
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with(needle))
        .expect(needle)
        + 1
}

#[test]
fn the_seed_itself_runs() {
    let (code, stderr, _) = run_scene("good", &seed());
    assert_eq!(code, Some(0), "{stderr}");
}

#[test]
fn missing_and_unknown_keys() {
    let s = seed();
    // `robot` and `[trajectory]` are the required keys (tests/minimal_scene.rs).
    let robot = s.lines().find(|l| l.starts_with("robot =")).unwrap();
    assert_bad(
        "missing",
        &s.replace(&format!("{robot}\n"), ""),
        Some(1),
        "missing field `robot`",
    );
    let unknown = s.replace("dt = 0.001\n", "dt = 0.001\nspeed = 3\n");
    assert_bad(
        "unknown",
        &unknown,
        Some(line_of(&unknown, "speed")),
        "unknown field `speed`",
    );
    let nested = s.replace("kp_ee = 4.0\n", "kp_ee = 4.0\nkp_ef = 1.0\n");
    assert_bad(
        "unknown_nested",
        &nested,
        Some(line_of(&nested, "kp_ef")),
        "unknown field `kp_ef`",
    );
}

#[test]
fn wrong_types() {
    let s = seed().replace("duration = 9.0", "duration = \"long\"");
    assert_bad("type", &s, Some(line_of(&s, "duration")), "invalid type");
    let s = seed().replace("policy = \"on-danger\"", "policy = \"sometimes\"");
    assert_bad(
        "variant",
        &s,
        Some(line_of(&s, "policy")),
        "unknown variant `sometimes`",
    );
}

#[test]
fn negative_duration_or_dt() {
    let s = seed().replace("duration = 9.0", "duration = -1.0");
    assert_bad(
        "duration",
        &s,
        Some(line_of(&s, "duration")),
        "duration must be a positive",
    );
    let s = seed().replace("dt = 0.001", "dt = -0.001");
    assert_bad("dt", &s, Some(line_of(&s, "dt")), "dt must be a positive");
}

#[test]
fn obstacle_intersecting_the_arm_at_the_start() {
    // A ball around the elbow at q0.
    let s = seed().replace(
        "position = [0.3825, -0.0238, 0.4664]",
        "position = [0.2526, 0.0512, 0.6164]",
    );
    assert_bad(
        "intersect",
        &s,
        Some(line_of(&s, "[[obstacles]]")),
        "intersects link",
    );
}

#[test]
fn robot_file_that_does_not_exist() {
    let s = seed().replace("lwr4.urdf", "lwr5.urdf");
    assert_bad("robot", &s, Some(line_of(&s, "robot")), "lwr5.urdf");
}

#[test]
fn initial_q_outside_the_joint_limits() {
    let s = seed().replace("q0 = [0.2, -0.7,", "q0 = [0.2, -2.7,");
    assert_bad("limits", &s, Some(line_of(&s, "q0")), "outside the limits");
    let s = seed().replace("q0 = [0.2, -0.7,", "q0 = [-0.7,");
    assert_bad("length", &s, Some(line_of(&s, "q0")), "q0 has 6 values");
}

#[test]
fn nan_anywhere() {
    let cases = [
        ("q0", "q0 = [0.2, -0.7,", "q0 = [0.2, nan,"),
        ("kp_ee", "kp_ee = 4.0", "kp_ee = nan"),
        ("damping", "lambda_max = 0.07", "lambda_max = nan"),
        (
            "repulsion",
            "v_max = 0.5, rho = 0.25, alpha = 6.0 }\nrepulsion_cp",
            "v_max = nan, rho = 0.25, alpha = 6.0 }\nrepulsion_cp",
        ),
        (
            "obstacle position",
            "position = [0.3825,",
            "position = [nan,",
        ),
        ("obstacle radius", "radius = 0.04", "radius = nan"),
        ("circle radius", "radius = 0.15", "radius = nan"),
        (
            "circle normal",
            "normal = [1.0, 0.0, 0.0]",
            "normal = [nan, 0.0, 0.0]",
        ),
    ];
    for (name, from, to) in cases {
        let s = seed();
        assert!(s.contains(from), "{name}: seed has no `{from}`");
        let (code, stderr, path) = run_scene(
            &format!("nan_{}", name.replace(' ', "_")),
            &s.replacen(from, to, 1),
        );
        assert_eq!(code, Some(2), "{name}: exit code {code:?}, stderr {stderr}");
        assert!(
            stderr.contains(&format!("{}:", path.display())),
            "{name}: {stderr}"
        );
    }
}

#[test]
fn a_scene_file_that_does_not_exist() {
    let out = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(["run", "no/such/scene.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/scene.toml"));
}

#[test]
fn bad_limits_section() {
    let base = seed() + "\n[limits]\nacceleration = [10, 10, 10, 10, 15, 15, 15]\n";
    let s = base.replace("acceleration = [10, 10,", "acceleration = [10,");
    assert_bad(
        "limits_length",
        &s,
        Some(line_of(&s, "[limits]")),
        "`limits.acceleration`: 6 values, the robot has 7 joints",
    );
    let s = base.replace("acceleration = [10, 10,", "acceleration = [10, -1,");
    assert_bad(
        "limits_negative",
        &s,
        Some(line_of(&s, "[limits]")),
        "limits.acceleration[1] = -1: expected a positive number",
    );
    // Without an acceleration limit a jerk-limited joint can overrun its position limits
    // (measured: up to 1.6 rad on scenes/ellipse.toml, on-danger): refused.
    let s = base.replace(
        "acceleration = [10, 10, 10, 10, 15, 15, 15]",
        "jerk = [5000, 5000, 5000, 5000, 7500, 7500, 7500]",
    );
    assert_bad(
        "limits_jerk_alone",
        &s,
        Some(line_of(&s, "[limits]")),
        "`limits.jerk`: joint `joint_1` has a jerk limit but no acceleration limit",
    );
    let s = base.replace("acceleration =", "jerks =");
    assert_bad(
        "limits_key",
        &s,
        Some(line_of(&s, "jerks")),
        "unknown field `jerks`",
    );
}

/// A key of a table-valued controller key, misspelt or missing, is named; a value of the wrong
/// kind says what the key takes, not the parser's internal type names ("data did not match any
/// variant of untagged enum", "expected struct DampingFile", as they said before).
#[test]
fn table_valued_keys_say_what_is_wrong_inside_them() {
    let s = seed();
    let damping = s.lines().find(|l| l.starts_with("damping =")).unwrap();
    let cases = [
        (
            r#"elevation_axis = { from = "link_5" }"#,
            "missing field `to`",
        ),
        (
            r#"elevation_axis = { from = "link_5", tu = "link_6" }"#,
            "unknown field `tu`, expected `from` or `to`",
        ),
        (
            "elevation_axis = 3",
            r#"expected "off" or a table { from = "LINK", to = "LINK" }"#,
        ),
        (
            "damping = 0.07",
            "expected a table: damping = { lambda_max = ..., sigma_threshold = ... }",
        ),
        (
            "damping = { lambda = 0.1 }",
            "unknown field `lambda`, expected `lambda_max` or `sigma_threshold`",
        ),
    ];
    for (i, (key, expected)) in cases.iter().enumerate() {
        let text = s
            .replace(&format!("{damping}\n"), "")
            .replace("[controller]\n", &format!("[controller]\n{key}\n"));
        let line = line_of(&text, key);
        assert_bad(&format!("table_key_{i}"), &text, Some(line), expected);
    }
}
