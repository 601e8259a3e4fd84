//! A scene that names only a robot, a path and its obstacles (`scenes/minimal.toml`) runs with
//! every other key at its documented default (docs/scenes.md).

use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn minimal() -> PathBuf {
    Path::new(ROOT).join("scenes/minimal.toml")
}

/// The file holds no key but `robot`, `[trajectory]` and `[[obstacles]]`, so the test is of the
/// defaults and not of keys that crept in.
#[test]
fn the_minimal_scene_names_a_robot_a_path_and_obstacles_only() {
    let text = std::fs::read_to_string(minimal()).unwrap();
    let table: toml::Table = text.parse().unwrap();
    let mut keys: Vec<&str> = table.keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["obstacles", "robot", "trajectory"]);
    assert!(table["trajectory"].get("time_law").is_none());
}

/// The defaults, as docs/scenes.md states them: the name is the file's stem, q0 bends every
/// LWR4 joint (limits ±2.97 / ±2.09 rad, so a quarter range is over 0.5) by 0.5 rad alternating
/// in sign, the duration is the circle's period, dt 1 ms, Rapier, `logs/minimal.mcap`.
#[test]
fn the_minimal_scene_takes_the_documented_defaults() {
    let scene = sim::Scene::load(&minimal()).unwrap();
    assert_eq!(scene.name, "minimal");
    assert!(scene.q0.is_empty(), "q0 is set once the robot is known");
    assert_eq!(scene.duration, 4.0);
    assert_eq!(scene.dt, 0.001);
    assert_eq!(scene.control_divider, 1);
    assert_eq!(scene.physics, sim::PhysicsMode::Rapier);
    assert_eq!(scene.output, Path::new("logs/minimal.mcap"));
    assert!(scene.controller.tasks.is_none(), "the report's stack");
    assert_eq!(scene.controller, {
        let mut c = control::ControllerConfig {
            dt: 0.001,
            ..control::ControllerConfig::default()
        };
        c.control_points.clear(); // whole-arm points, made once the robot is loaded
        c
    });
    let prepared = sim::Prepared::new(scene, &sim::RunOptions::default()).unwrap();
    assert_eq!(
        prepared.scene.q0,
        [0.5, -0.5, 0.5, -0.5, 0.5, -0.5, 0.5],
        "the default q0"
    );
}

/// `tpm ARGS` run in `dir`, which must succeed.
fn tpm_in(dir: &Path, args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "tpm {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The end-effector task's error statistic `key` (`max`, `rms`, `last`) of a summary JSON, m.
fn end_effector_error(summary: &serde_json::Value, key: &str) -> f64 {
    let ee = summary["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "end_effector")
        .unwrap();
    ee["error"][key].as_f64().unwrap()
}

/// `tpm run scenes/minimal.toml` from an empty folder: exit 0, the log at the default output
/// under that folder, 4000 ticks of the Rapier arm, no contact, the end-effector on the path.
#[test]
fn the_minimal_scene_runs() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("minimal_scene");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    tpm_in(
        &dir,
        &[
            "run",
            minimal().to_str().unwrap(),
            "--summary-json",
            "s.json",
        ],
    );
    let log = dir.join("logs/minimal.mcap");
    assert!(std::fs::metadata(&log).unwrap().len() > 0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    assert_eq!(summary["scene"], "minimal");
    assert_eq!(summary["physics"], "rapier");
    assert_eq!(summary["ticks"], 4000);
    assert_eq!(summary["contacts"], 0);
    let max = end_effector_error(&summary, "max");
    assert!(max < 1e-3, "end-effector error {max} m");
}

/// A 5 cm circle about z, one lap in `period` s, and a ball 1.4 m from the base: the path and
/// obstacle of a scene that only tests that a robot runs.
fn circle_and_far_ball(period: f64) -> String {
    format!(
        r#"
[trajectory]
type = "circle"
radius = 0.05
normal = [0.0, 0.0, 1.0]
start_direction = [1.0, 0.0, 0.0]
period = {period:?}

[[obstacles]]
name = "ball"
shape = {{ type = "ball", radius = 0.05 }}
position = [1.0, 1.0, 0.0]
"#
    )
}

/// A six-joint arm (the shipped UR5) in a scene with no `[limits]` section: the LWR4's seven
/// acceleration limits are not forced on it (they were, and the run was refused); it runs with
/// its URDF's position and velocity limits and the default 10 rad/s^2 on every joint, kept from
/// the first tick, and `tpm check-limits` reads the log's limits the same way.
#[test]
fn a_six_joint_arm_runs_without_a_limits_section() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("six_joints_no_limits");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let robots = Path::new(ROOT).join("robots");
    let scene = dir.join("ur5-minimal.toml");
    std::fs::write(
        &scene,
        format!(
            r#"robot = "{}"
package_dirs = ["{}"]
tip_link = "tool0"
{}"#,
            robots.join("ur_description/urdf/ur5_robot.urdf").display(),
            robots.display(),
            circle_and_far_ball(4.0),
        ),
    )
    .unwrap();
    let loaded = sim::Scene::load(&scene).unwrap();
    let prepared = sim::Prepared::new(loaded, &sim::RunOptions::default()).unwrap();
    assert_eq!(
        prepared.controller.config().limits,
        control::LimitsSpec {
            acceleration: Some(vec![10.0; 6]),
            jerk: None
        }
    );
    let log = dir.join("ur5.mcap");
    let (scene_arg, log_arg) = (scene.to_str().unwrap(), log.to_str().unwrap());
    tpm_in(
        &dir,
        &["run", scene_arg, "--duration", "0.3", "--out", log_arg],
    );
    let check = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(["check-limits", log.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    assert!(
        report["limits"]
            .as_str()
            .unwrap()
            .contains("the default 10 rad/s^2 on every joint"),
        "{}",
        report["limits"]
    );
    let joints = report["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 6);
    for j in joints {
        assert_eq!(j["acceleration"], 10.0, "{j}");
        assert!(j["qddot"].as_f64().unwrap() <= 10.0 * (1.0 + 1e-9), "{j}");
        assert!(j["velocity"].as_f64().unwrap() > 0.0, "{j}");
    }
    assert_eq!(report["accepted"], true, "every limit kept");
    assert_eq!(check.status.code(), Some(0));
    // The same limits, and their source, from the scene file itself.
    let again = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(["check-limits", log.to_str().unwrap(), "--json"])
        .args(["--scene", scene.to_str().unwrap()])
        .output()
        .unwrap();
    let again: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    let from = again["limits"].as_str().unwrap();
    assert!(
        from.contains("the default 10 rad/s^2 on every joint"),
        "{from}"
    );
    assert_eq!(again["joints"], report["joints"]);
}

/// Bodies with a point mass and a zero inertia, each on its own joint's axis (so the second
/// joint's inertia is zero, as a thin link's about its axis is): the URDF is taken (as urdfdom
/// takes it) and the Rapier arm follows the command without a NaN or a contact.
#[test]
fn point_mass_links_run_on_the_rapier_arm() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("point_masses");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let link = |name: &str| {
        format!(
            r#"<link name="{name}"><inertial><mass value="1"/><inertia ixx="0" iyy="0" izz="0"/></inertial></link>"#
        )
    };
    let joint = |name: &str, parent: &str, child: &str, at: &str| {
        format!(
            r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/><origin xyz="{at}"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>"#
        )
    };
    let urdf = format!(
        "<robot name=\"points\">\n{}\n{}\n{}\n{}\n{}\n</robot>\n",
        r#"<link name="base"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1"/></inertial></link>"#,
        link("a"),
        link("b"),
        joint("j1", "base", "a", "0 0 0.1"),
        joint("j2", "a", "b", "0.3 0 0"),
    );
    std::fs::write(dir.join("points.urdf"), urdf).unwrap();
    let scene = dir.join("points.toml");
    std::fs::write(
        &scene,
        format!(
            "robot = \"points.urdf\"\n\n[controller]\nelevation_axis = \"off\"\n{}",
            circle_and_far_ball(2.0)
        ),
    )
    .unwrap();
    tpm_in(&dir, &["run", "points.toml", "--summary-json", "s.json"]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    assert_eq!(summary["contacts"], 0);
    let final_error = end_effector_error(&summary, "last");
    assert!(
        final_error < 5e-3,
        "end-effector error at the end {final_error} m"
    );
    let peak = summary["joint_rates"][0]["peak"].as_f64().unwrap();
    assert!(
        peak > 0.1 && peak.is_finite(),
        "joint 1 moved: {peak} rad/s"
    );
}
