//! Third-party arms as their URDFs ship (robots/panda_description, robots/ur_description):
//! meshes through package_dirs, convex-hull colliders, a root named `world`, gripper joints off
//! the chain in /tf and /joint_states, mesh geometry drawn as ModelPrimitive; the scene keys
//! ee_link, ee_offset and elevation_axis with their errors; a missing mesh refused with the
//! URDF, the line and the path tried.

use foxglove::schemas::{FrameTransforms, JointStates, SceneUpdate};
use prost::Message;
use sim::{Prepared, RunOptions, Scene};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

mod common;
use common::tpm;

fn tmp(name: &str) -> PathBuf {
    common::tmp("robots", name)
}

/// Every message of `topic`, decoded as `M`.
fn messages<M: Message + Default>(bytes: &[u8], topic: &str) -> Vec<M> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| M::decode(&m.data[..]).expect("decodes"))
        .collect()
}

fn validate(path: &Path) {
    let validator = root().join("../shared/tools/mcap-check/validate_mcap.py");
    let deps = Command::new("python3")
        .args(["-c", "import mcap, foxglove_schemas_protobuf"])
        .status();
    if !validator.exists() || !deps.is_ok_and(|s| s.success()) {
        eprintln!("note: the Python MCAP validator is missing; .ci/run installs it");
        return;
    }
    let out = Command::new("python3")
        .arg(&validator)
        .arg(path)
        .arg("--strict")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}: {text}", path.display());
}

/// Runs `scene` for `duration` s with its log at `out`; the summary's contact count.
fn run_logged(scene: &str, duration: f64, out: &Path) -> u64 {
    let o = tpm(&[
        "run",
        root().join("scenes").join(scene).to_str().unwrap(),
        "--duration",
        &duration.to_string(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let line = stdout.lines().find(|l| l.starts_with("contacts")).unwrap();
    line.split_whitespace().last().unwrap().parse().unwrap()
}

#[test]
fn the_panda_is_drawn_whole_with_its_fingers_held_at_rest() {
    let out = tmp("panda.mcap");
    assert_eq!(run_logged("panda.toml", 0.2, &out), 0);
    validate(&out);
    let bytes = std::fs::read(&out).unwrap();

    let states: Vec<JointStates> = messages(&bytes, "/joint_states");
    let names: Vec<&str> = states[0].joints.iter().map(|j| j.name.as_str()).collect();
    let mut want: Vec<String> = (1..=7).map(|i| format!("panda_joint{i}")).collect();
    want.extend(["panda_finger_joint1".into(), "panda_finger_joint2".into()]);
    assert_eq!(names, want);
    for s in &states {
        for finger in &s.joints[7..] {
            // URDF default 0, inside the finger limits [0, 0.04].
            assert_eq!((finger.position, finger.velocity), (Some(0.0), Some(0.0)));
        }
    }

    let tf: Vec<FrameTransforms> = messages(&bytes, "/tf");
    let pairs: Vec<(&str, &str)> = tf[0]
        .transforms
        .iter()
        .map(|t| (t.parent_frame_id.as_str(), t.child_frame_id.as_str()))
        .collect();
    for finger in ["panda_leftfinger", "panda_rightfinger"] {
        assert!(pairs.contains(&("panda_hand", finger)), "{pairs:?}");
    }
    assert!(pairs.contains(&("world", "panda_link0")), "{pairs:?}");

    // Every link with geometry is drawn, frame-locked; the meshes as embedded STL.
    let robot: Vec<SceneUpdate> = messages(&bytes, "/scene/robot");
    let entities: Vec<_> = robot.iter().flat_map(|u| &u.entities).collect();
    let mut drawn: Vec<&str> = entities.iter().map(|e| e.frame_id.as_str()).collect();
    drawn.sort();
    let mut want: Vec<String> = (0..=7).map(|i| format!("panda_link{i}")).collect();
    want.extend(["panda_hand", "panda_leftfinger", "panda_rightfinger"].map(String::from));
    want.sort();
    assert_eq!(drawn, want);
    for e in &entities {
        assert!(e.frame_locked, "{}", e.id);
        if e.frame_id.starts_with("panda_link") || e.frame_id == "panda_hand" {
            assert_eq!(e.models.len(), 1, "{}", e.id);
            let m = &e.models[0];
            assert_eq!(m.media_type, "model/stl");
            // The file's own bytes: a binary STL's triangle count matches its length.
            let n = u32::from_le_bytes(m.data[80..84].try_into().unwrap()) as usize;
            assert_eq!(m.data.len(), 84 + 50 * n, "{}", e.id);
        } else {
            assert!(!e.cubes.is_empty(), "{}: the fingers are boxes", e.id);
        }
    }
}

#[test]
fn a_root_named_world_has_no_transform_to_itself() {
    let out = tmp("ur5.mcap");
    assert_eq!(run_logged("ur5.toml", 0.2, &out), 0);
    validate(&out);
    let bytes = std::fs::read(&out).unwrap();
    let tf: Vec<FrameTransforms> = messages(&bytes, "/tf");
    for m in &tf {
        assert!(
            m.transforms
                .iter()
                .all(|t| t.parent_frame_id != t.child_frame_id),
            "a self-transform"
        );
        assert_eq!(m.transforms[0].parent_frame_id, "world");
        assert_eq!(m.transforms[0].child_frame_id, "base_link");
    }
}

/// The shipped scenes through `Prepared`: the resolved controller links and the whole-arm
/// points, one per moving link.
#[test]
fn shipped_scenes_resolve_their_links_and_run_without_contact() {
    for (scene, ee, from, to, points) in [
        (
            "panda.toml",
            "panda_hand_tcp",
            "panda_link8",
            "panda_link7",
            (1..=7)
                .map(|i| format!("panda_link{i}"))
                .collect::<Vec<_>>(),
        ),
        (
            "ur5.toml",
            "tool0",
            "tool0",
            "wrist_3_link",
            [
                "shoulder_link",
                "upper_arm_link",
                "forearm_link",
                "wrist_1_link",
                "wrist_2_link",
                "wrist_3_link",
            ]
            .map(String::from)
            .to_vec(),
        ),
    ] {
        let scene = Scene::load(&root().join("scenes").join(scene)).unwrap();
        let options = RunOptions::default();
        let mut prepared = Prepared::new(scene, &options).unwrap();
        let c = prepared.controller.config();
        assert_eq!(
            (
                c.ee_link.as_str(),
                c.elevation_from.as_str(),
                c.elevation_to.as_str()
            ),
            (ee, from, to)
        );
        let names: Vec<&str> = c.control_points.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, points);
        assert!(c.control_points.iter().all(|p| p.whole_link));
        let summary = sim::run(
            &mut prepared,
            &AtomicBool::new(false),
            &mut |_, _| {},
            &mut |_: &sim::TickFrame| {},
        )
        .unwrap();
        assert_eq!(summary.contacts, 0, "{}", prepared.scene.name);
        let ee = summary.task_error("end_effector");
        assert!(ee.max < 2e-3, "{}: {}", prepared.scene.name, ee.max);
    }
}

/// A scene file in the temporary folder that names `robot` absolutely (10 ms, no physics).
fn scene_file(name: &str, robot: &Path, extra_top: &str, controller: &str) -> PathBuf {
    let path = tmp(&format!("{name}.toml"));
    common::lwr4_scene(&path, robot, extra_top, controller, 0.01, "none");
    path
}

fn prepare(path: &Path) -> Result<Prepared, String> {
    let scene = Scene::load(path).map_err(|e| e.to_string())?;
    Prepared::new(scene, &RunOptions::default()).map_err(|e| e.to_string())
}

#[test]
fn controller_link_keys_default_to_the_lwr4_and_name_their_line_when_wrong() {
    let lwr4 = root().join("robots/lwr4.urdf");
    let p = prepare(&scene_file("defaults", &lwr4, "", "")).unwrap();
    let c = p.controller.config();
    let d = control::ControllerConfig::default();
    assert_eq!(
        (
            &c.ee_link,
            c.ee_offset,
            &c.elevation_from,
            &c.elevation_to,
            c.elevation_mode
        ),
        (
            &d.ee_link,
            d.ee_offset,
            &d.elevation_from,
            &d.elevation_to,
            d.elevation_mode
        )
    );

    let p = prepare(&scene_file(
        "keys",
        &lwr4,
        "",
        "ee_link = \"link_7\"\nee_offset = [0.0, 0.0, 0.1]\nelevation_axis = { from = \"link_3\", to = \"link_4\" }",
    ))
    .unwrap();
    let c = p.controller.config();
    assert_eq!(
        (
            c.ee_link.as_str(),
            c.ee_offset,
            c.elevation_from.as_str(),
            c.elevation_to.as_str()
        ),
        ("link_7", [0.0, 0.0, 0.1], "link_3", "link_4")
    );
    // The controlled point is ee_offset in link_7: the path starts there.
    let mut data = kinematics::KinematicsData::new(p.controller.chain());
    kinematics::forward_kinematics(p.controller.chain(), &mut data, &p.scene.q0);
    let flange = data.frame_pose(p.controller.chain().frame("flange").unwrap());
    let start = p.trajectory().sample(0.0).0;
    // flange is 0.078 m along link_7's z from its origin: 0.022 m short of the offset.
    let along = flange.rotation * nalgebra::Vector3::z();
    assert!(
        (start - (flange.translation.vector + along * 0.022))
            .coords
            .norm()
            < 1e-12
    );

    let off = prepare(&scene_file("off", &lwr4, "", "elevation_axis = \"off\"")).unwrap();
    assert_eq!(
        off.controller.config().elevation_mode,
        control::ElevationMode::Off
    );

    // Each wrong name is an error at its own key (line 16, the first of [controller]).
    for (key, line) in [
        ("ee_link = \"hand\"", "ee_link"),
        (
            "elevation_axis = { from = \"link_5\", to = \"wrist\" }",
            "elevation_axis",
        ),
        ("elevation_axis = \"on\"", "elevation_axis"),
    ] {
        let err = prepare(&scene_file("bad", &lwr4, "", key))
            .err()
            .expect("refused");
        assert!(err.contains("bad.toml:16:"), "{key}: {err}");
        assert!(err.contains(line), "{key}: {err}");
    }
}

#[test]
fn a_missing_mesh_is_refused_at_the_scenes_package_dirs_with_the_urdf_line_and_the_path_tried() {
    let urdf = std::fs::read_to_string(root().join("robots/panda_description/urdf/panda.urdf"))
        .unwrap()
        .replace("collision/link3.stl", "collision/link3-missing.stl");
    let line = urdf
        .lines()
        .position(|l| l.contains("link3-missing.stl"))
        .unwrap()
        + 1;
    let robot = tmp("panda-missing.urdf");
    std::fs::write(&robot, urdf).unwrap();
    let packages = format!("package_dirs = [\"{}\"]", root().join("robots").display());
    let scene = scene_file("missing", &robot, &packages, "");
    let o = tpm(&["run", scene.to_str().unwrap(), "--no-log"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let tried = root().join("robots/panda_description/meshes/collision/link3-missing.stl");
    for needle in [
        // The scene's `package_dirs` line (line 3: `extra_top`), where the folders are given.
        format!("{}:3:", scene.display()),
        robot.display().to_string(),
        format!("line {line}"),
        tried.display().to_string(),
    ] {
        assert!(stderr.contains(&needle), "`{needle}` not in {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// The shipped Panda scene with its ball replaced by `obstacle` (a TOML `[[obstacles]]` body).
fn panda_with(name: &str, obstacle: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenes/panda.toml")).unwrap();
    let head = &text[..text.find("[[obstacles]]").unwrap()];
    let head = head
        .replace("\"../robots", &format!("\"{}/robots", root().display()))
        .replace("logs/panda.mcap", "unused.mcap");
    let path = tmp(&format!("{name}.toml"));
    std::fs::write(&path, format!("{head}[[obstacles]]\n{obstacle}\n")).unwrap();
    path
}

#[test]
fn an_obstacle_inside_a_mesh_link_at_t0_is_refused_and_one_pushed_in_counts_contacts() {
    // A small ball at the origin of panda_link4 (the elbow, inside the hulls of links 3 and 4).
    let inside = panda_with(
        "inside",
        "name = \"pebble\"\nshape = { type = \"ball\", radius = 0.02 }\nposition = [-0.165, 0.0, 0.615]",
    );
    let o = tpm(&["run", inside.to_str().unwrap(), "--no-log"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("obstacle `pebble` intersects link `panda_link")
            && stderr.contains("at t = 0"),
        "{stderr}"
    );
    // 8 cm off the elbow it is accepted (the hull is not the bounding box of the arm).
    let beside = panda_with(
        "beside",
        "name = \"pebble\"\nshape = { type = \"ball\", radius = 0.02 }\nposition = [-0.165, 0.0, 0.75]",
    );
    assert!(prepare(&beside).is_ok(), "{:?}", prepare(&beside).err());

    // A slab driven into the forearm at 0.8 m/s: faster than the repulsion (0.5 m/s) can
    // take the arm away, so Rapier counts contacts between the slab and the link hulls.
    let pushed = panda_with(
        "pushed",
        "name = \"slab\"\nshape = { type = \"cuboid\", half_extents = [0.3, 0.02, 0.3] }\n\
         position = [0.0, 0.45, 0.65]\nmotion = { type = \"linear\", velocity = [0.0, -0.8, 0.0] }",
    );
    // On the Rapier arm a contact is a touching pair of the slab and a link hull; with exact
    // integration, a tick with a link's closest point inside the slab. The slab drives joints
    // past their position limits: the run must go on (the limits then give the fastest way
    // back), not stop on an empty joint box.
    for physics in ["rapier", "none"] {
        let o = tpm(&[
            "run",
            pushed.to_str().unwrap(),
            "--no-log",
            "--duration",
            "0.5",
            "--physics",
            physics,
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{physics}: {stdout}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let contacts: u64 = stdout
            .lines()
            .find(|l| l.starts_with("contacts"))
            .and_then(|l| l.split_whitespace().last())
            .unwrap()
            .parse()
            .unwrap();
        assert!(contacts >= 1, "{physics}: {stdout}");
    }
}

/// An arm whose URDF effort limit is below what holding it against gravity at q0 takes (as
/// TALOS's left arm ships, docs/robots.md): `tpm run` warns before the run, naming the URDF,
/// the joint's line and the two torques, and the summary reports how far the physics arm fell
/// behind the command and, when the lag passed its threshold, the torque holding the arm there
/// took against the limit. With the limit as shipped there is no warning and the lag stays
/// small.
#[test]
fn an_arm_too_weak_to_hold_itself_is_warned_of_and_its_lag_reported() {
    let common::WeakLwr4 {
        shipped,
        weak,
        at: second,
        needed,
    } = common::weak_lwr4(&common::Q0);
    let joint_line = shipped[..second]
        .rfind("<joint ")
        .map(|at| shipped[..at].matches('\n').count() + 1)
        .unwrap();

    for (name, urdf, warned) in [("shipped", &shipped, false), ("weak", &weak, true)] {
        let path = tmp(&format!("lwr4_{name}.urdf"));
        std::fs::write(&path, urdf).unwrap();
        let scene = tmp(&format!("hold_{name}.toml"));
        let controller = r#"elevation_axis = "off""#;
        common::lwr4_scene(&scene, &path, "", controller, 0.5, "rapier");
        let json = tmp(&format!("hold_{name}.json"));
        let out = tpm(&[
            "run",
            scene.to_str().unwrap(),
            "--no-log",
            "--summary-json",
            json.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let lag = summary["physics_lag"]["max"].as_f64().unwrap();
        let warnings = summary["warnings"].as_array().unwrap();
        if warned {
            let place = format!("{}:{joint_line}:", path.display());
            assert!(
                stderr.contains("warning: ") && stderr.contains(&place),
                "no located warning in {stderr}"
            );
            assert!(stderr.contains("joint `joint_2`"), "{stderr}");
            assert!(
                stderr.contains(&format!("needs {needed:.3} N m")),
                "{stderr}"
            );
            assert_eq!(warnings.len(), 1, "{warnings:?}");
            assert_eq!(summary["physics_lag"]["joint"], "joint_2");
            assert!(lag > 0.05, "the weak arm lagged only {lag} rad");
            // The lag's onset, and its cause: the weight the motor cannot carry.
            let onset = &summary["lag_onset"];
            assert_eq!(onset["joint"], "joint_2", "{onset}");
            assert!(onset["lag"].as_f64().unwrap() > onset["threshold"].as_f64().unwrap());
            let limit = onset["effort_limit"].as_f64().unwrap();
            assert!((limit - 0.5 * needed).abs() < 1e-3, "{onset}");
            assert!(onset["holding_torque"].as_f64().unwrap() > limit, "{onset}");
            let table = String::from_utf8_lossy(&out.stdout);
            assert!(table.contains("physics lag passed"), "{table}");
        } else {
            assert!(!stderr.contains("warning"), "{stderr}");
            assert!(warnings.is_empty(), "{warnings:?}");
            assert!(lag < 1e-3, "the arm as shipped lagged {lag} rad");
            assert!(summary["lag_onset"].is_null(), "{}", summary["lag_onset"]);
        }
    }
}

/// An inertia with a negative principal moment (TIAGo's antennas ship one, on 1 mg placeholder
/// links of its base) parses: on a link fixed to the arm's base, which the physics arm does not
/// simulate, the scene runs; on a link the arm carries it is refused at that `<inertia>`'s line.
#[test]
fn an_impossible_inertia_is_refused_only_on_a_link_the_physics_arm_moves() {
    let antenna = |parent: &str| {
        fixtures::lwr4_urdf().replacen(
            "</robot>",
            &format!(
                r#"  <link name="antenna">
    <inertial>
      <mass value="0.000001"/>
      <inertia ixx="2.4e-8" ixy="6.1e-8" ixz="1.2e-8" iyy="2.8e-8" iyz="7.7e-9" izz="3.8e-8"/>
    </inertial>
  </link>
  <joint name="antenna_joint" type="fixed">
    <parent link="{parent}"/>
    <child link="antenna"/>
  </joint>
</robot>"#
            ),
            1,
        )
    };
    for (parent, runs) in [("link_0", true), ("link_4", false)] {
        let urdf = antenna(parent);
        let path = tmp(&format!("lwr4_antenna_on_{parent}.urdf"));
        std::fs::write(&path, &urdf).unwrap();
        let scene = scene_file(
            &format!("antenna_{parent}"),
            &path,
            r#"tip_link = "flange""#,
            "",
        );
        let text = std::fs::read_to_string(&scene)
            .unwrap()
            .replace(r#"physics = "none""#, r#"physics = "rapier""#);
        std::fs::write(&scene, text).unwrap();
        let out = tpm(&["run", scene.to_str().unwrap(), "--no-log"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        if runs {
            assert!(out.status.success(), "{parent}: {stderr}");
        } else {
            assert_eq!(out.status.code(), Some(2), "{parent}: {stderr}");
            let line = urdf[..urdf.find("<inertia ixx=\"2.4e-8\"").unwrap()]
                .matches('\n')
                .count()
                + 1;
            let place = format!("{}:{line}:", path.display());
            assert!(stderr.contains(&place), "{place} not in {stderr}");
            assert!(stderr.contains("link `antenna`"), "{stderr}");
            assert!(stderr.contains("negative principal moment"), "{stderr}");
        }
    }
    // `tpm kinematics` does not read masses: it takes the URDF either way.
    let path = tmp("lwr4_antenna_on_link_4.urdf");
    let out = tpm(&[
        "kinematics",
        path.to_str().unwrap(),
        "--q",
        "0,0,0,0,0,0,0",
        "--tip",
        "flange",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A third-party arm's link and joint names run longer than the LWR4's: the summary's tables
/// widen their first column to the longest name, so every row of a table keeps its columns
/// (each line of a table as long as its header).
#[test]
fn the_summary_tables_keep_their_columns_for_long_names() {
    let long = "a_control_point_named_like_a_vendor_link";
    let scene = tmp("long_names.toml");
    let controller = format!(r#"control_points = [{{ name = "{long}", link = "link_4" }}]"#);
    common::lwr4_scene(
        &scene,
        &fixtures::lwr4_path(),
        "",
        &controller,
        0.01,
        "none",
    );
    let out = tpm(&["run", scene.to_str().unwrap(), "--no-log"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    for header in ["point ", "task "] {
        let table: Vec<&str> = stdout
            .lines()
            .skip_while(|l| !l.starts_with(header))
            .take_while(|l| !l.is_empty())
            .collect();
        assert!(table.iter().any(|l| l.starts_with(long)), "{stdout}");
        let width = table[0].chars().count();
        for line in &table {
            assert_eq!(line.chars().count(), width, "`{line}` in\n{stdout}");
        }
    }
}
