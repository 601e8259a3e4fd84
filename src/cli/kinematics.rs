//! `tpm kinematics ROBOT.urdf --q q1,...,qn [--point LINK:x,y,z]... [--frame LINK]... [--json]
//! [--base L] [--tip L]`: the joint names in column order, every link frame's world pose, each
//! point's world position and 3 x n position Jacobian, and each asked frame's 6 x n Jacobian.

use super::{CliError, write_stdout};
use kinematics::{
    Chain, KinematicsData, Robot, forward_kinematics, frame_jacobian, parse_urdf, point_jacobian,
    point_world,
};
use nalgebra::{Matrix3xX, Matrix6xX, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// URDF file of the robot.
    robot: PathBuf,
    /// Joint values in chain order, comma-separated (rad for revolute, m for prismatic joints).
    #[arg(long, value_name = "Q1,...,QN", allow_hyphen_values = true)]
    q: String,
    /// A point given in a link's frame, whose world position and Jacobian are printed.
    /// Repeatable.
    #[arg(long = "point", value_name = "LINK:X,Y,Z", allow_hyphen_values = true)]
    points: Vec<String>,
    /// A link whose 6 x n frame Jacobian (linear rows, then angular, world-aligned, at the
    /// link frame's origin) is printed. Repeatable.
    #[arg(long = "frame", value_name = "LINK")]
    frame_links: Vec<String>,
    /// Print one JSON object {"joints": [...], "frames": [...], "points": [...],
    /// "frame_jacobians": [...]} instead of text.
    #[arg(long)]
    json: bool,
    /// First link of the chain [default: the URDF's root link].
    #[arg(long, value_name = "LINK")]
    base: Option<String>,
    /// Last link of the chain [default: the single leaf link below the base].
    #[arg(long, value_name = "LINK")]
    tip: Option<String>,
}

#[derive(Serialize)]
struct Output<'a> {
    /// The moving joints, in the order of q and of every Jacobian's columns.
    joints: Vec<&'a str>,
    frames: Vec<FrameOut<'a>>,
    points: Vec<PointOut<'a>>,
    frame_jacobians: Vec<FrameJacobianOut<'a>>,
}

#[derive(Serialize)]
struct FrameJacobianOut<'a> {
    link: &'a str,
    position: [f64; 3],
    /// Rows vx, vy, vz, wx, wy, wz.
    jacobian: [Vec<f64>; 6],
}

#[derive(Serialize)]
struct FrameOut<'a> {
    link: &'a str,
    position: [f64; 3],
    rotation: [[f64; 3]; 3],
}

#[derive(Serialize)]
struct PointOut<'a> {
    link: &'a str,
    offset: [f64; 3],
    position: [f64; 3],
    jacobian: [Vec<f64>; 3],
}

pub fn main(args: Args) -> Result<(), CliError> {
    let text =
        kinematics::read_text(&args.robot, kinematics::urdf::MAX_URDF_BYTES).map_err(|e| {
            CliError::input(match e {
                kinematics::TextError::Utf8 { line, column, .. } => {
                    format!("{}:{line}:{column}: invalid UTF-8", args.robot.display())
                }
                e => format!("{}: {e}", args.robot.display()),
            })
        })?;
    let robot = parse_urdf(&text).map_err(|e| CliError::input(e.located(&args.robot)))?;
    let in_file =
        |e: &dyn std::fmt::Display| CliError::input(format!("{}: {e}", args.robot.display()));
    let base = match &args.base {
        Some(base) => base.clone(),
        None => default_base(&robot).map_err(|(e, second)| {
            CliError::input(format!("{}: {e}", urdf_place(&args.robot, &text, second)))
        })?,
    };
    let tip = match &args.tip {
        Some(tip) => tip.clone(),
        None => default_tip(&robot, &base).map_err(|e| in_file(&e))?,
    };
    let chain = Chain::from_robot(&robot, &base, &tip).map_err(|e| in_file(&e))?;
    let q = parse_q(&args.q, &chain)?;
    let points = args
        .points
        .iter()
        .map(|p| parse_point(p, &chain, &args.robot))
        .collect::<Result<Vec<_>, _>>()?;

    for link in &args.frame_links {
        check_link(link, &chain, &args.robot)
            .map_err(|why| CliError::input(format!("--frame `{link}`: {why}")))?;
    }

    let mut data = KinematicsData::new(&chain);
    forward_kinematics(&chain, &mut data, &q);
    let frames = chain
        .frames()
        .iter()
        .map(|info| {
            let pose = data.frame_pose(chain.frame(&info.name).expect("frame of the chain"));
            let r = pose.rotation.to_rotation_matrix();
            FrameOut {
                link: &info.name,
                position: pose.translation.vector.into(),
                rotation: std::array::from_fn(|row| std::array::from_fn(|col| r[(row, col)])),
            }
        })
        .collect();
    let mut jac = Matrix3xX::zeros(chain.dof());
    let points = points
        .iter()
        .map(|(link, offset)| {
            let frame = chain.frame(link).expect("checked while parsing");
            point_jacobian(&chain, &data, frame, offset, &mut jac);
            PointOut {
                link,
                offset: (*offset).into(),
                position: point_world(&chain, &data, frame, offset).coords.into(),
                jacobian: std::array::from_fn(|row| jac.row(row).iter().copied().collect()),
            }
        })
        .collect();
    let mut jac6 = Matrix6xX::zeros(chain.dof());
    let frame_jacobians = args
        .frame_links
        .iter()
        .map(|link| {
            let frame = chain.frame(link).expect("checked above");
            frame_jacobian(&chain, &data, frame, &mut jac6);
            FrameJacobianOut {
                link,
                position: data.frame_pose(frame).translation.vector.into(),
                jacobian: std::array::from_fn(|row| jac6.row(row).iter().copied().collect()),
            }
        })
        .collect();
    let output = Output {
        joints: chain.joints().iter().map(|j| j.name.as_str()).collect(),
        frames,
        points,
        frame_jacobians,
    };

    let text = if args.json {
        serde_json::to_string(&output).map_err(|e| CliError::runtime(e.to_string()))? + "\n"
    } else {
        render_text(&output)
    };
    write_stdout(&text)
}

/// The URDF's root link, or why there is none and the second root (located in the error).
fn default_base(robot: &Robot) -> Result<String, (String, Option<&str>)> {
    match robot.root_links()[..] {
        [root] => Ok(root.to_string()),
        ref roots => Err((
            format!("no single root link (found {}): pass --base", list(roots)),
            roots.get(1).copied(),
        )),
    }
}

/// `path:line:column` of link `link`, or the file alone.
fn urdf_place(path: &Path, text: &str, link: Option<&str>) -> String {
    match link {
        Some(link) => kinematics::urdf::element_place(path, text, "link", link),
        None => path.display().to_string(),
    }
}

/// The single leaf link that hangs below `base`.
fn default_tip(robot: &Robot, base: &str) -> Result<String, String> {
    let leaves: Vec<&str> = robot
        .leaf_links()
        .into_iter()
        .filter(|leaf| Chain::from_robot(robot, base, leaf).is_ok())
        .collect();
    match leaves[..] {
        [leaf] => Ok(leaf.to_string()),
        _ => Err(format!(
            "no unique serial path from `{base}`: the leaf links below it are {}; pass --tip",
            list(&leaves)
        )),
    }
}

fn list(names: &[&str]) -> String {
    if names.is_empty() {
        "none".to_string()
    } else {
        names
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn parse_numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|v| match v.trim() {
            "" => Err(format!("empty value in `{text}`")),
            v => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("`{v}` is not a finite number")),
        })
        .collect()
}

fn parse_q(text: &str, chain: &Chain) -> Result<Vec<f64>, CliError> {
    let q = parse_numbers(text).map_err(|e| CliError::input(format!("--q: {e}")))?;
    if q.len() != chain.dof() {
        let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
        return Err(CliError::input(format!(
            "--q has {} values, but the chain has {} moving joints ({})",
            q.len(),
            chain.dof(),
            names.join(", ")
        )));
    }
    Ok(q)
}

fn parse_point<'a>(
    text: &'a str,
    chain: &Chain,
    robot: &Path,
) -> Result<(&'a str, Vector3<f64>), CliError> {
    let bad = |why: String| CliError::input(format!("--point `{text}`: {why}"));
    let (link, xyz) = text
        .rsplit_once(':')
        .ok_or_else(|| bad("expected LINK:X,Y,Z".to_string()))?;
    check_link(link, chain, robot).map_err(&bad)?;
    match parse_numbers(xyz).map_err(&bad)?[..] {
        [x, y, z] => Ok((link, Vector3::new(x, y, z))),
        ref v => Err(bad(format!(
            "expected three coordinates, found {}",
            v.len()
        ))),
    }
}

fn check_link(link: &str, chain: &Chain, robot: &Path) -> Result<(), String> {
    if chain.frame(link).is_some() {
        return Ok(());
    }
    let names: Vec<&str> = chain.frames().iter().map(|f| f.name.as_str()).collect();
    Err(format!(
        "unknown link `{link}` (the links of the chain in {} are {})",
        robot.display(),
        names.join(", ")
    ))
}

fn render_text(output: &Output) -> String {
    use std::fmt::Write as _;
    let row = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:>10.6}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut s = String::new();
    let width = output
        .frames
        .iter()
        .map(|f| f.link.len())
        .max()
        .unwrap_or(0);
    let joints = output.joints.join(", ");
    let _ = writeln!(
        s,
        "joints (the order of --q and of the Jacobian columns): {joints}"
    );
    let _ = writeln!(s, "frames (world position [m]; rotation matrix rows):");
    for f in &output.frames {
        let _ = writeln!(s, "  {:width$}  position {}", f.link, row(&f.position));
        for (i, r) in f.rotation.iter().enumerate() {
            let label = if i == 0 { "rotation" } else { "" };
            let _ = writeln!(s, "  {:width$}  {label:8} {}", "", row(r));
        }
    }
    if !output.points.is_empty() {
        let _ = writeln!(s, "points (jacobian columns: {joints}):");
        for p in &output.points {
            let _ = writeln!(s, "  {} + [{}]", p.link, row(&p.offset).trim_start());
            let _ = writeln!(s, "    position {}", row(&p.position));
            for (i, r) in p.jacobian.iter().enumerate() {
                let label = if i == 0 { "jacobian" } else { "" };
                let _ = writeln!(s, "    {label:8} {}", row(r));
            }
        }
    }
    if !output.frame_jacobians.is_empty() {
        let _ = writeln!(
            s,
            "frame jacobians (rows vx vy vz wx wy wz; columns: {joints}):"
        );
        for f in &output.frame_jacobians {
            let _ = writeln!(s, "  {}  position {}", f.link, row(&f.position));
            for (i, r) in f.jacobian.iter().enumerate() {
                let label = if i == 0 { "jacobian" } else { "" };
                let _ = writeln!(s, "    {label:8} {}", row(r));
            }
        }
    }
    s
}
