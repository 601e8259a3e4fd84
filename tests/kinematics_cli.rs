//! `tpm kinematics` through the binary: its JSON against the DH chain, its text output, and
//! exit code 2 with a clear message (never a panic) for each kind of bad input.

use kinematics::{Chain, DhParam, KinematicsData, forward_kinematics, point_jacobian, point_world};
use nalgebra::{Matrix3xX, Vector3};
use std::path::PathBuf;
use std::process::{Command, Output};

fn lwr4() -> String {
    fixtures::lwr4_path().display().to_string()
}

fn tpm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tpm"))
        .arg("kinematics")
        .args(args)
        .output()
        .expect("run tpm")
}

/// Writes `text` to a scratch file named `name` and returns its path.
fn scratch(name: &str, text: &str) -> String {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

/// Runs tpm expecting bad input: exit code 2, no panic, a message containing every `needle`.
fn assert_input_error(args: &[&str], needles: &[&str]) {
    let out = tpm(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: stderr {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: `{needle}` not in: {stderr}"
        );
    }
}

const Q: [f64; 7] = [-0.7, 0.4, -1.2, 1.1, 0.3, -0.9, 2.0];

#[test]
fn json_frames_and_point_jacobians_match_the_dh_chain() {
    let q = Q.map(|v| v.to_string()).join(",");
    let out = tpm(&[
        &lwr4(),
        "--q",
        &q,
        "--point",
        "link_3:0,0,0.2",
        "--point",
        "flange:0.01,-0.02,0.03",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();

    let chain = Chain::from_dh(&DhParam::lwr4());
    let mut data = KinematicsData::new(&chain);
    forward_kinematics(&chain, &mut data, &Q);
    let number = |v: &serde_json::Value| v.as_f64().unwrap();

    let frames = json["frames"].as_array().unwrap();
    assert_eq!(frames.len(), chain.frames().len());
    for (f, info) in frames.iter().zip(chain.frames()) {
        assert_eq!(f["link"], info.name.as_str());
        let pose = data.frame_pose(chain.frame(&info.name).unwrap());
        let r = pose.rotation.to_rotation_matrix();
        for i in 0..3 {
            assert!((number(&f["position"][i]) - pose.translation.vector[i]).abs() < 1e-12);
            for j in 0..3 {
                assert!((number(&f["rotation"][i][j]) - r[(i, j)]).abs() < 1e-12);
            }
        }
    }

    let points = json["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    let mut jac = Matrix3xX::zeros(7);
    for (p, (link, offset)) in points.iter().zip([
        ("link_3", Vector3::new(0.0, 0.0, 0.2)),
        ("flange", Vector3::new(0.01, -0.02, 0.03)),
    ]) {
        assert_eq!(p["link"], link);
        let frame = chain.frame(link).unwrap();
        let world = point_world(&chain, &data, frame, &offset);
        point_jacobian(&chain, &data, frame, &offset, &mut jac);
        for i in 0..3 {
            assert_eq!(number(&p["offset"][i]), offset[i]);
            assert!((number(&p["position"][i]) - world[i]).abs() < 1e-12);
            let row = p["jacobian"][i].as_array().unwrap();
            assert_eq!(row.len(), 7);
            for j in 0..7 {
                assert!((number(&row[j]) - jac[(i, j)]).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn text_output_lists_every_link_and_point() {
    let out = tpm(&[
        &lwr4(),
        "--q",
        "-0.7,0,0,0,0,0,0",
        "--point",
        "link_4:0,0,0",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    for i in 0..=7 {
        assert!(text.contains(&format!("link_{i}")), "{text}");
    }
    assert!(
        text.contains("flange") && text.contains("jacobian"),
        "{text}"
    );
}

/// The README: `tpm kinematics` prints "the joint names (column order)". The text output names
/// them on its first line even with no `--point` or `--frame`, so that a user can tell which
/// value of `--q` goes to which joint.
#[test]
fn text_output_names_the_joints_in_the_order_of_q_first() {
    let out = tpm(&[&lwr4(), "--q", "0,0,0,0,0,0,0"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let names: Vec<String> = (1..=7).map(|i| format!("joint_{i}")).collect();
    assert_eq!(
        text.lines().next(),
        Some(
            format!(
                "joints (the order of --q and of the Jacobian columns): {}",
                names.join(", ")
            )
            .as_str()
        ),
        "{text}"
    );
}

#[test]
fn base_and_tip_select_a_sub_chain() {
    let out = tpm(&[
        &lwr4(),
        "--q",
        "0.1,0.2",
        "--base",
        "link_2",
        "--tip",
        "link_4",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let links: Vec<&str> = json["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["link"].as_str().unwrap())
        .collect();
    assert_eq!(links, ["link_2", "link_3", "link_4"]);
}

#[test]
fn missing_file_is_an_input_error_naming_it() {
    assert_input_error(
        &["/nonexistent/arm.urdf", "--q", "0"],
        &["/nonexistent/arm.urdf"],
    );
}

#[test]
fn malformed_xml_is_an_input_error_with_file_and_line() {
    let path = scratch(
        "malformed.urdf",
        "<robot name=\"r\">\n  <link name=\"a\">\n  </lnk>\n</robot>\n",
    );
    assert_input_error(&[&path, "--q", "0"], &[&format!("{path}:3:")]);
}

const TREE: &str = r#"<robot name="tree">
  <link name="base"/><link name="left"/><link name="right"/>
  <joint name="jl" type="continuous"><parent link="base"/><child link="left"/></joint>
  <joint name="jr" type="continuous"><parent link="base"/><child link="right"/></joint>
</robot>"#;

#[test]
fn tree_without_unique_path_is_an_input_error() {
    let path = scratch("tree.urdf", TREE);
    assert_input_error(
        &[&path, "--q", "0"],
        &["no unique serial path", "`left`", "`right`"],
    );
    assert_input_error(
        &[&path, "--q", "0", "--base", "left", "--tip", "right"],
        &["no unique serial path from `left` to `right`"],
    );
}

#[test]
fn floating_and_planar_joints_are_input_errors_naming_joint_and_line() {
    for kind in ["floating", "planar"] {
        let text = format!(
            "<robot name=\"r\">\n  <link name=\"a\"/>\n  <link name=\"b\"/>\n  <joint name=\"loose\" type=\"{kind}\">\n    <parent link=\"a\"/><child link=\"b\"/>\n  </joint>\n</robot>\n"
        );
        let path = scratch(&format!("{kind}.urdf"), &text);
        assert_input_error(
            &[&path, "--q", "0"],
            &["`loose`", kind, &format!("{path}:4:")],
        );
    }
}

#[test]
fn unknown_link_in_point_is_an_input_error() {
    assert_input_error(
        &[&lwr4(), "--q", "0,0,0,0,0,0,0", "--point", "link_9:0,0,0"],
        &["unknown link `link_9`"],
    );
    assert_input_error(
        &[&lwr4(), "--q", "0,0,0,0,0,0,0", "--point", "flange:0,0"],
        &["three coordinates"],
    );
    assert_input_error(
        &[&lwr4(), "--q", "0,0,0,0,0,0,0", "--point", "flange"],
        &["LINK:X,Y,Z"],
    );
}

#[test]
fn q_of_wrong_length_is_an_input_error() {
    assert_input_error(
        &[&lwr4(), "--q", "0,0,0"],
        &["--q has 3 values", "7 moving joints"],
    );
}

#[test]
fn q_with_a_non_number_is_an_input_error() {
    assert_input_error(&[&lwr4(), "--q", "0,0,abc,0,0,0,0"], &["--q", "`abc`"]);
    assert_input_error(&[&lwr4(), "--q", "0,0,NaN,0,0,0,0"], &["--q", "`NaN`"]);
    assert_input_error(&[&lwr4(), "--q", ""], &["--q"]);
}

/// A chain of every moving joint kind, non-DH origins, a fixed joint whose axis urdfdom
/// ignores (`0 0 0`), and a root named `world`.
const MIXED: &str = r#"<robot name="mixed">
  <link name="world"/>
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="tool"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="a"/>
    <origin xyz="0.1 0 0.2" rpy="0 0 0.3"/><axis xyz="0 0 0"/></joint>
  <joint name="spin" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.05 0.1" rpy="0.2 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="slide" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0.1 0 0" rpy="0 0.4 0"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.5" upper="0.5" effort="10" velocity="1"/></joint>
  <joint name="bend" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0 0 0.3" rpy="0.1 -0.3 0.5"/><axis xyz="0 1 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
  <joint name="flange" type="fixed"><parent link="d"/><child link="tool"/>
    <origin xyz="0.05 0.02 0.1" rpy="0 0.5 0"/><axis xyz="0 0 0"/></joint>
</robot>"#;

/// (position, rotation rows) of `link` from `tpm kinematics --json` at q.
fn pose_of(
    json: &serde_json::Value,
    link: &str,
) -> (nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>) {
    let f = json["frames"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["link"] == link)
        .unwrap();
    let n = |v: &serde_json::Value| v.as_f64().unwrap();
    let p = nalgebra::Vector3::from_fn(|i, _| n(&f["position"][i]));
    let r = nalgebra::Matrix3::from_fn(|i, j| n(&f["rotation"][i][j]));
    (p, r)
}

fn json_at(urdf: &str, q: &[f64], frames: &[&str]) -> serde_json::Value {
    let q = q
        .iter()
        .map(|v| format!("{v:.17}"))
        .collect::<Vec<_>>()
        .join(",");
    let mut args = vec![urdf, "--q", &q, "--json"];
    for f in frames {
        args.extend(["--frame", f]);
    }
    let out = tpm(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The 6 x n frame Jacobians against central finite differences of the printed frame poses
/// (linear: dp/dq_j; angular: the axial vector of dR/dq_j R^T), columns in the printed joint
/// order.
#[test]
fn json_frame_jacobians_match_finite_differences_with_joint_names_in_column_order() {
    let urdf = scratch("mixed.urdf", MIXED);
    let q = [0.7, 0.12, -0.9];
    let frames = ["b", "d", "tool"];
    let json = json_at(&urdf, &q, &frames);
    let names: Vec<&str> = json["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, ["spin", "slide", "bend"]);
    let frame_names: Vec<&str> = json["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["link"].as_str().unwrap())
        .collect();
    assert_eq!(frame_names, ["world", "a", "b", "c", "d", "tool"]);
    let jacobians = json["frame_jacobians"].as_array().unwrap();
    assert_eq!(jacobians.len(), frames.len());
    let h = 1e-6;
    for (jac, link) in jacobians.iter().zip(frames) {
        assert_eq!(jac["link"], link);
        let rows = jac["jacobian"].as_array().unwrap();
        assert_eq!(rows.len(), 6);
        for j in 0..q.len() {
            let at = |dq: f64| {
                let mut qq = q;
                qq[j] += dq;
                pose_of(&json_at(&urdf, &qq, &[]), link)
            };
            let ((p1, r1), (p0, r0)) = (at(h), at(-h));
            let dp = (p1 - p0) / (2.0 * h);
            let w = (r1 - r0) / (2.0 * h) * pose_of(&json, link).1.transpose();
            let omega = nalgebra::Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            let column: Vec<f64> = rows.iter().map(|r| r[j].as_f64().unwrap()).collect();
            for k in 0..3 {
                assert!(
                    (column[k] - dp[k]).abs() < 1e-7,
                    "{link} col {j} v{k}: {column:?} vs {dp}"
                );
                assert!(
                    (column[3 + k] - omega[k]).abs() < 1e-7,
                    "{link} col {j} w{k}: {column:?} vs {omega}"
                );
            }
        }
    }
}
