//! Setup shared by the `tpm` binary's integration tests (`mod common;`): the binary itself, a
//! temporary folder per test file, its JSON output, the LWR4 scene of the robot tests and an
//! LWR4 too weak to hold itself. Each test file uses a part of it.
#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `name` in the test file's own folder `dir` under cargo's temporary folder.
pub fn tmp(dir: &str, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `tpm ARGS` run in the repository's root.
pub fn tpm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run tpm")
}

/// The JSON `out` printed, or a panic with what it printed.
pub fn json(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// The LWR4 q0 of the robot tests' scenes.
pub const Q0: [f64; 7] = [0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0];

/// A scene file at `path` that names `robot` absolutely: the LWR4's [`Q0`] on a 1 s linear
/// path, `duration` s on `physics`, with `extra_top` among the top-level keys and
/// `controller` among the controller's.
pub fn lwr4_scene(
    path: &Path,
    robot: &Path,
    extra_top: &str,
    controller: &str,
    duration: f64,
    physics: &str,
) {
    let name = path.file_stem().unwrap().to_string_lossy();
    let text = format!(
        r#"name = "{name}"
robot = "{}"
{extra_top}
q0 = {Q0:?}
duration = {duration}
dt = 0.001
physics = "{physics}"
output = "unused.mcap"

[trajectory]
type = "linear"
to = [0.3, 0.0, 0.8]
duration = 1.0

[controller]
{controller}
policy = "on-danger"
solver = "tpm"
kp_ee = 4.0
kp_elevation = 2.0
critical = 0.1
dangerous = 0.2
repulsion_ee = {{ v_max = 0.5, rho = 0.25, alpha = 6.0 }}
repulsion_cp = {{ v_max = 0.5, rho = 0.25, alpha = 6.0 }}
"#,
        robot.display()
    );
    std::fs::write(path, text).unwrap();
}

/// An LWR4 too weak to hold itself: `joint_2`'s effort limit at half the torque that holding
/// the arm at `q0` takes.
pub struct WeakLwr4 {
    /// The shipped URDF's text.
    pub shipped: String,
    /// The same with `joint_2`'s effort halved.
    pub weak: String,
    /// The byte offset of that `effort` attribute in both.
    pub at: usize,
    /// The holding torque of `joint_2` at `q0`, N m.
    pub needed: f64,
}

/// [`WeakLwr4`] at `q0`.
pub fn weak_lwr4(q0: &[f64]) -> WeakLwr4 {
    let robot = kinematics::load_urdf(&fixtures::lwr4_path()).unwrap();
    let chain = kinematics::Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let needed = sim::holding_torques(&robot, &chain, q0, [0.0, 0.0, -9.81]).unwrap()[1].abs();
    let shipped = fixtures::lwr4_urdf();
    let marker = r#"effort="176.0""#;
    let second = shipped.match_indices(marker).nth(1).unwrap().0;
    let mut weak = shipped.clone();
    weak.replace_range(
        second..second + marker.len(),
        &format!(r#"effort="{:.3}""#, 0.5 * needed),
    );
    WeakLwr4 {
        shipped,
        weak,
        at: second,
        needed,
    }
}
