//! The URDF robot description as plain data: links (inertial, collision and visual geometry)
//! and joints (origin, axis, limits). `Chain` is built from it; `sim` reads the geometry and
//! inertias from it to build the physics arm.

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use roxmltree::{Document, Node};
use std::path::{Path, PathBuf};

/// A whole URDF `<robot>`, links and joints in document order.
#[derive(Clone, Debug)]
pub struct Robot {
    /// The robot's name.
    pub name: String,
    /// Every link, in file order.
    pub links: Vec<Link>,
    /// Every joint, in file order.
    pub joints: Vec<Joint>,
}

/// A `<link>`.
#[derive(Clone, Debug)]
pub struct Link {
    /// The link name.
    pub name: String,
    /// Mass properties, if given.
    pub inertial: Option<Inertial>,
    /// `<collision>` geometries.
    pub collisions: Vec<Geometry>,
    /// `<visual>` geometries.
    pub visuals: Vec<Geometry>,
}

/// `<inertial>`: mass and inertia tensor about the centre of mass, in the frame `origin`
/// (relative to the link frame).
#[derive(Clone, Debug)]
pub struct Inertial {
    /// Centre of mass and inertia frame in the link frame.
    pub origin: Isometry3<f64>,
    /// Mass (kg).
    pub mass: f64,
    /// Inertia about the centre of mass, in the `origin` frame (kg m²).
    pub inertia: Matrix3<f64>,
}

impl Inertial {
    /// The most negative principal moment of `inertia` (kg m²), when one is below rounding
    /// (`-1e-12` times the largest in magnitude), or not finite: no body has it. A zero
    /// inertia (a point mass, a placeholder link) and a singular one (a thin rod's zero moment
    /// about its axis) are positive semi-definite, as urdfdom and Pinocchio take them.
    pub fn negative_moment(&self) -> Option<f64> {
        let moments = self.inertia.symmetric_eigenvalues();
        let largest = moments.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let lowest = moments.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        (!lowest.is_finite() || lowest < -1e-12 * largest).then_some(lowest)
    }
}

/// One `<collision>` or `<visual>` element: a shape placed at `origin` in the link frame.
#[derive(Clone, Debug)]
pub struct Geometry {
    /// Pose of the shape in the link frame.
    pub origin: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
    /// 1-based line and column of the shape element (`<mesh>`, `<box>`...) in the URDF text.
    pub line: u32,
    /// 1-based column of the shape element.
    pub column: u32,
    /// The mesh file's triangles and bytes, for a `<mesh>` once [`crate::load_meshes`] ran.
    pub mesh: Option<std::sync::Arc<crate::mesh::MeshData>>,
}

/// URDF shapes. Cylinders and capsules have their axis along the local z axis (URDF convention).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// `<box size>`.
    Box {
        /// Full edge lengths (m).
        size: Vector3<f64>,
    },
    /// `<cylinder radius length>`, axis along z.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Length along z (m).
        length: f64,
    },
    /// `<sphere radius>`.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// `<capsule radius length>`: not in the URDF spec, but common (length of the cylinder part).
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Length of the cylinder part along z (m).
        length: f64,
    },
    /// `<mesh filename scale>`.
    Mesh {
        /// The mesh file as the URDF names it.
        filename: String,
        /// Scale along x, y, z.
        scale: Vector3<f64>,
    },
}

/// The joint types the chain supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis within limits.
    Revolute,
    /// Rotation about the axis without position limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
    /// No motion.
    Fixed,
}

/// A `<joint>`.
#[derive(Clone, Debug)]
pub struct Joint {
    /// The joint name.
    pub name: String,
    /// Its type.
    pub kind: JointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// Pose of the joint frame (and of the child link at q = 0) in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Joint axis in the joint frame (default x, as URDF says).
    pub axis: Unit<Vector3<f64>>,
    /// `<limit>`, if given.
    pub limit: Option<Limit>,
}

/// `<limit>`. Position limits are absent (infinite) for continuous joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// Lower position limit (rad or m).
    pub lower: f64,
    /// Upper position limit (rad or m).
    pub upper: f64,
    /// Effort limit (N m or N).
    pub effort: f64,
    /// Velocity limit (rad/s or m/s).
    pub velocity: f64,
}

impl Joint {
    /// The position a joint off the controlled chain is held at: its URDF default, 0, clamped
    /// into the position limits (0 for a fixed joint).
    pub fn rest_position(&self) -> f64 {
        match (self.kind, self.limit) {
            (JointKind::Revolute | JointKind::Prismatic, Some(l)) if l.lower <= l.upper => {
                0.0_f64.clamp(l.lower, l.upper)
            }
            _ => 0.0,
        }
    }

    /// Pose of the child link in the parent link at joint position `q`:
    /// origin · Rot(axis, q) (revolute, continuous), origin · Trans(q axis) (prismatic), origin.
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        joint_transform(self.kind, &self.origin, &self.axis, q)
    }
}

/// Pose of a joint's child in its parent at position `q`, for a joint of `kind` at `origin`
/// with `axis` (see [`Joint::transform`]).
pub fn joint_transform(
    kind: JointKind,
    origin: &Isometry3<f64>,
    axis: &Unit<Vector3<f64>>,
    q: f64,
) -> Isometry3<f64> {
    match kind {
        JointKind::Revolute | JointKind::Continuous => {
            origin * UnitQuaternion::from_axis_angle(axis, q)
        }
        JointKind::Prismatic => origin * Translation3::from(axis.into_inner() * q),
        JointKind::Fixed => *origin,
    }
}

impl Robot {
    /// Links that are no joint's child (a well-formed URDF has exactly one: the root).
    pub fn root_links(&self) -> Vec<&str> {
        self.links
            .iter()
            .filter(|l| !self.joints.iter().any(|j| j.child == l.name))
            .map(|l| l.name.as_str())
            .collect()
    }

    /// Links that are no joint's parent.
    pub fn leaf_links(&self) -> Vec<&str> {
        self.links
            .iter()
            .filter(|l| !self.joints.iter().any(|j| j.parent == l.name))
            .map(|l| l.name.as_str())
            .collect()
    }

    /// The link named `name`.
    pub fn link(&self, name: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.name == name)
    }
}

/// Why a URDF could not be read. Positions are 1-based line and column in the text.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
    /// An error in a file: its path around the error.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// The error in the text.
        source: Box<UrdfError>,
    },
    /// Not well-formed XML.
    #[error("line {line}, column {column}: malformed XML: {message}")]
    Xml {
        /// Line, 1-based.
        line: u32,
        /// Column, 1-based.
        column: u32,
        /// What went wrong.
        message: String,
    },
    /// An element or attribute is missing or malformed.
    #[error("line {line}, column {column}: <{element}>: expected {expected}")]
    Invalid {
        /// Line, 1-based.
        line: u32,
        /// Column, 1-based.
        column: u32,
        /// The element.
        element: String,
        /// What was expected.
        expected: String,
    },
    /// A joint type outside revolute, continuous, prismatic and fixed.
    #[error(
        "line {line}, column {column}: joint `{joint}` has type `{kind}`, which is not supported \
         (expected revolute, continuous, prismatic or fixed)"
    )]
    UnsupportedJoint {
        /// Line, 1-based.
        line: u32,
        /// Column, 1-based.
        column: u32,
        /// The joint name.
        joint: String,
        /// Its type as written.
        kind: String,
    },
    /// A `<mesh>` whose file cannot be found or read.
    #[error(transparent)]
    Mesh(Box<MeshError>),
}

/// A `<mesh>` whose file cannot be found or read (`path` is the URDF).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
#[error(
    "{}: line {line}, column {column}: mesh `{filename}`: {reason} (tried {})",
    path.display(),
    tried_list(tried)
)]
pub struct MeshError {
    /// The URDF.
    pub path: PathBuf,
    /// 1-based line of the `<mesh>` element.
    pub line: u32,
    /// 1-based column of the `<mesh>` element.
    pub column: u32,
    /// Its `filename` attribute.
    pub filename: String,
    /// Every path looked at.
    pub tried: Vec<PathBuf>,
    /// What went wrong.
    pub reason: String,
}

fn tried_list(tried: &[PathBuf]) -> String {
    if tried.is_empty() {
        "nothing: no package_dirs and no ROS_PACKAGE_PATH".to_string()
    } else {
        tried
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl UrdfError {
    /// 1-based (line, column) of the offending element, if the error has one.
    pub fn position(&self) -> Option<(u32, u32)> {
        match self {
            Self::Xml { line, column, .. }
            | Self::Invalid { line, column, .. }
            | Self::UnsupportedJoint { line, column, .. } => Some((*line, *column)),
            Self::Mesh(m) => Some((m.line, m.column)),
            Self::InFile { source, .. } => source.position(),
            Self::Io { .. } => None,
        }
    }
}

impl UrdfError {
    /// `path:line:column: message` (or `path: message` without a position).
    pub fn located(&self, path: &Path) -> String {
        let text = match self {
            Self::InFile { source, .. } => source.to_string(),
            e => e.to_string(),
        };
        match self.position() {
            Some((l, c)) => {
                let prefix = format!("line {l}, column {c}: ");
                let message = text.strip_prefix(&prefix).unwrap_or(&text);
                format!("{}:{l}:{c}: {message}", path.display())
            }
            None => format!("{}: {text}", path.display()),
        }
    }
}

/// URDF files larger than this are refused before they are read (meshes are separate files).
pub const MAX_URDF_BYTES: u64 = 64 << 20;
/// Links (and joints) a URDF may have.
pub const MAX_LINKS: usize = 10_000;

/// `path:line:column` of the `<tag name="name">` element in URDF `text` (`path` alone when it
/// is not found), for errors found after parsing.
pub fn element_place(path: &Path, text: &str, tag: &str, name: &str) -> String {
    let found = Document::parse(text).ok().and_then(|doc| {
        doc.root_element()
            .children()
            .find(|n| n.has_tag_name(tag) && n.attribute("name") == Some(name))
            .map(|n| doc.text_pos_at(n.range().start))
    });
    match found {
        Some(pos) => format!("{}:{}:{}", path.display(), pos.row, pos.col),
        None => path.display().to_string(),
    }
}

/// `path:line:column` of the `<inertia>` of link `link` in URDF `text` (the link's place when
/// it has none, `path` alone when there is no such link).
pub fn inertia_place(path: &Path, text: &str, link: &str) -> String {
    let found = Document::parse(text).ok().and_then(|doc| {
        let l = doc
            .root_element()
            .children()
            .find(|n| n.has_tag_name("link") && n.attribute("name") == Some(link))?;
        let at = l
            .descendants()
            .find(|n| n.has_tag_name("inertia"))
            .unwrap_or(l);
        Some(doc.text_pos_at(at.range().start))
    });
    match found {
        Some(pos) => format!("{}:{}:{}", path.display(), pos.row, pos.col),
        None => path.display().to_string(),
    }
}

/// Reads and parses a URDF file; every error names the file.
pub fn load_urdf(path: &Path) -> Result<Robot, UrdfError> {
    let text = crate::text::read_text(path, MAX_URDF_BYTES).map_err(|e| match e {
        crate::TextError::Io(source) => UrdfError::Io {
            path: path.to_path_buf(),
            source,
        },
        crate::TextError::Utf8 { line, column, .. } => UrdfError::InFile {
            path: path.to_path_buf(),
            source: Box::new(UrdfError::Xml {
                line: line as u32,
                column: column as u32,
                message: "invalid UTF-8: a URDF is UTF-8 text".into(),
            }),
        },
        e => UrdfError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        },
    })?;
    parse_urdf(&text).map_err(|e| UrdfError::InFile {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

/// Parses the text of a URDF `<robot>`. Unknown elements are ignored (as ROS does); what the
/// model needs is checked: numbers are finite, names are unique, joints name existing links,
/// every link has at most one parent joint, joint axes are non-zero.
pub fn parse_urdf(text: &str) -> Result<Robot, UrdfError> {
    let doc = Document::parse(text).map_err(|e| {
        let pos = e.pos();
        UrdfError::Xml {
            line: pos.row,
            column: pos.col,
            message: e.to_string(),
        }
    })?;
    let p = Parser { doc: &doc };
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(p.invalid(root, "a <robot> root element"));
    }
    let name = root.attribute("name").unwrap_or_default().to_string();
    if let Some(extra) = root
        .children()
        .filter(|n| n.has_tag_name("link") || n.has_tag_name("joint"))
        .nth(2 * MAX_LINKS)
    {
        return Err(p.invalid(
            extra,
            &format!("at most {MAX_LINKS} links and {MAX_LINKS} joints"),
        ));
    }
    let mut links: Vec<Link> = Vec::new();
    let mut joints: Vec<Joint> = Vec::new();
    for node in root.children().filter(Node::is_element) {
        match node.tag_name().name() {
            "link" => {
                let link = p.link(node)?;
                if links.iter().any(|l| l.name == link.name) {
                    return Err(p.invalid(
                        node,
                        &format!("a unique link name, `{}` is already used", link.name),
                    ));
                }
                links.push(link);
            }
            "joint" => {
                let joint = p.joint(node)?;
                if joints.iter().any(|j| j.name == joint.name) {
                    return Err(p.invalid(
                        node,
                        &format!("a unique joint name, `{}` is already used", joint.name),
                    ));
                }
                joints.push(joint);
            }
            _ => {}
        }
    }
    // Link references are checked after all links are known (URDF allows any order).
    let joint_nodes: Vec<Node> = root
        .children()
        .filter(|n| n.is_element() && n.tag_name().name() == "joint")
        .collect();
    for (joint, node) in joints.iter().zip(&joint_nodes) {
        for (role, link) in [("parent", &joint.parent), ("child", &joint.child)] {
            if !links.iter().any(|l| &l.name == link) {
                return Err(p.invalid(
                    p.child(*node, role).unwrap_or(*node),
                    &format!("a {role} link defined in the file, found no link `{link}`"),
                ));
            }
        }
        if joint.parent == joint.child {
            return Err(p.invalid(*node, "different parent and child links"));
        }
        if let Some(other) = joints
            .iter()
            .find(|o| o.child == joint.child && o.name != joint.name)
        {
            return Err(p.invalid(
                *node,
                &format!(
                    "one parent joint per link, but link `{}` is also the child of joint `{}`",
                    joint.child, other.name
                ),
            ));
        }
    }
    Ok(Robot {
        name,
        links,
        joints,
    })
}

struct Parser<'a, 'input> {
    doc: &'a Document<'input>,
}

impl Parser<'_, '_> {
    fn pos(&self, node: Node) -> (u32, u32) {
        let pos = self.doc.text_pos_at(node.range().start);
        (pos.row, pos.col)
    }

    fn invalid(&self, node: Node, expected: &str) -> UrdfError {
        let (line, column) = self.pos(node);
        UrdfError::Invalid {
            line,
            column,
            element: node.tag_name().name().to_string(),
            expected: expected.to_string(),
        }
    }

    fn child<'a, 'input>(&self, node: Node<'a, 'input>, tag: &str) -> Option<Node<'a, 'input>> {
        node.children()
            .find(|n| n.is_element() && n.tag_name().name() == tag)
    }

    fn attr<'a>(&self, node: Node<'a, '_>, name: &str) -> Result<&'a str, UrdfError> {
        node.attribute(name)
            .ok_or_else(|| self.invalid(node, &format!("attribute `{name}`")))
    }

    fn number(&self, node: Node, name: &str) -> Result<f64, UrdfError> {
        let text = self.attr(node, name)?;
        parse_finite(text).ok_or_else(|| {
            self.invalid(
                node,
                &format!("a finite number in `{name}`, found `{text}`"),
            )
        })
    }

    fn number_or(&self, node: Node, name: &str, default: f64) -> Result<f64, UrdfError> {
        if node.attribute(name).is_some() {
            self.number(node, name)
        } else {
            Ok(default)
        }
    }

    fn vector3(&self, node: Node, name: &str) -> Result<Vector3<f64>, UrdfError> {
        let text = self.attr(node, name)?;
        let values: Vec<Option<f64>> = text.split_whitespace().map(parse_finite).collect();
        match values[..] {
            [Some(x), Some(y), Some(z)] => Ok(Vector3::new(x, y, z)),
            _ => Err(self.invalid(
                node,
                &format!("three finite numbers in `{name}`, found `{text}`"),
            )),
        }
    }

    fn vector3_or(
        &self,
        node: Node,
        name: &str,
        default: Vector3<f64>,
    ) -> Result<Vector3<f64>, UrdfError> {
        if node.attribute(name).is_some() {
            self.vector3(node, name)
        } else {
            Ok(default)
        }
    }

    /// `<origin xyz rpy>` child of `node`; identity if absent. rpy are fixed-axis roll, pitch,
    /// yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
    fn origin(&self, node: Node) -> Result<Isometry3<f64>, UrdfError> {
        let Some(origin) = self.child(node, "origin") else {
            return Ok(Isometry3::identity());
        };
        let xyz = self.vector3_or(origin, "xyz", Vector3::zeros())?;
        let rpy = self.vector3_or(origin, "rpy", Vector3::zeros())?;
        Ok(Isometry3::from_parts(
            Translation3::from(xyz),
            UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
        ))
    }

    fn link(&self, node: Node) -> Result<Link, UrdfError> {
        let name = self.attr(node, "name")?.to_string();
        let inertial = match self.child(node, "inertial") {
            Some(n) => Some(self.inertial(n)?),
            None => None,
        };
        let mut collisions = Vec::new();
        let mut visuals = Vec::new();
        for child in node.children().filter(Node::is_element) {
            match child.tag_name().name() {
                "collision" => collisions.push(self.geometry(child)?),
                "visual" => visuals.push(self.geometry(child)?),
                _ => {}
            }
        }
        Ok(Link {
            name,
            inertial,
            collisions,
            visuals,
        })
    }

    fn inertial(&self, node: Node) -> Result<Inertial, UrdfError> {
        let origin = self.origin(node)?;
        let mass_node = self
            .child(node, "mass")
            .ok_or_else(|| self.invalid(node, "a <mass value> child"))?;
        let mass = self.number(mass_node, "value")?;
        if mass < 0.0 {
            return Err(self.invalid(mass_node, &format!("a non-negative mass, found {mass}")));
        }
        let i = self
            .child(node, "inertia")
            .ok_or_else(|| self.invalid(node, "an <inertia ixx ixy ixz iyy iyz izz> child"))?;
        let [ixx, ixy, ixz, iyy, iyz, izz] = [
            self.number(i, "ixx")?,
            self.number_or(i, "ixy", 0.0)?,
            self.number_or(i, "ixz", 0.0)?,
            self.number(i, "iyy")?,
            self.number_or(i, "iyz", 0.0)?,
            self.number(i, "izz")?,
        ];
        let inertia = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        // A tensor with a negative principal moment parses (urdfdom takes it, and shipped
        // URDFs have one on a placeholder link, as TIAGo's antennas): the physics arm refuses it
        // only on a body it simulates ([`Inertial::negative_moment`]).
        Ok(Inertial {
            origin,
            mass,
            inertia,
        })
    }

    fn geometry(&self, node: Node) -> Result<Geometry, UrdfError> {
        let origin = self.origin(node)?;
        let g = self
            .child(node, "geometry")
            .ok_or_else(|| self.invalid(node, "a <geometry> child"))?;
        let shape_node = g.children().find(Node::is_element).ok_or_else(|| {
            self.invalid(
                g,
                "a <box>, <cylinder>, <sphere>, <capsule> or <mesh> child",
            )
        })?;
        let positive = |name: &str| -> Result<f64, UrdfError> {
            let v = self.number(shape_node, name)?;
            if v > 0.0 {
                Ok(v)
            } else {
                Err(self.invalid(shape_node, &format!("a positive `{name}`, found {v}")))
            }
        };
        let shape = match shape_node.tag_name().name() {
            "box" => {
                let size = self.vector3(shape_node, "size")?;
                if size.iter().any(|&s| s <= 0.0) {
                    return Err(self.invalid(shape_node, "three positive sizes in `size`"));
                }
                Shape::Box { size }
            }
            "cylinder" => Shape::Cylinder {
                radius: positive("radius")?,
                length: positive("length")?,
            },
            "capsule" => Shape::Capsule {
                radius: positive("radius")?,
                length: positive("length")?,
            },
            "sphere" => Shape::Sphere {
                radius: positive("radius")?,
            },
            "mesh" => Shape::Mesh {
                filename: self.attr(shape_node, "filename")?.to_string(),
                scale: self.vector3_or(shape_node, "scale", Vector3::repeat(1.0))?,
            },
            _ => {
                return Err(self.invalid(
                    shape_node,
                    "a <box>, <cylinder>, <sphere>, <capsule> or <mesh> shape",
                ));
            }
        };
        let (line, column) = self.pos(shape_node);
        Ok(Geometry {
            origin,
            shape,
            line,
            column,
            mesh: None,
        })
    }

    fn joint(&self, node: Node) -> Result<Joint, UrdfError> {
        let name = self.attr(node, "name")?.to_string();
        let kind_text = self.attr(node, "type")?;
        let kind = match kind_text {
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            "prismatic" => JointKind::Prismatic,
            "fixed" => JointKind::Fixed,
            "floating" | "planar" => {
                let (line, column) = self.pos(node);
                return Err(UrdfError::UnsupportedJoint {
                    line,
                    column,
                    joint: name,
                    kind: kind_text.to_string(),
                });
            }
            _ => {
                return Err(self.invalid(
                    node,
                    &format!(
                        "type revolute, continuous, prismatic or fixed for joint `{name}`, found `{kind_text}`"
                    ),
                ));
            }
        };
        let link_of = |tag: &str| -> Result<String, UrdfError> {
            let n = self
                .child(node, tag)
                .ok_or_else(|| self.invalid(node, &format!("a <{tag} link> child")))?;
            Ok(self.attr(n, "link")?.to_string())
        };
        let parent = link_of("parent")?;
        let child = link_of("child")?;
        let origin = self.origin(node)?;
        // urdfdom reads no axis for a fixed joint: whatever it says is ignored.
        let axis = match self.child(node, "axis") {
            Some(_) if kind == JointKind::Fixed => Vector3::x_axis(),
            Some(a) => {
                let v = self.vector3(a, "xyz")?;
                Unit::try_new(v, 1e-9).ok_or_else(|| self.invalid(a, "a non-zero axis in `xyz`"))?
            }
            None => Vector3::x_axis(),
        };
        let limit = match self.child(node, "limit") {
            Some(l) => {
                let (lower, upper) = if kind == JointKind::Continuous {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (
                        self.number_or(l, "lower", 0.0)?,
                        self.number_or(l, "upper", 0.0)?,
                    )
                };
                if lower > upper {
                    return Err(self.invalid(
                        l,
                        &format!("lower <= upper, found lower {lower} > upper {upper}"),
                    ));
                }
                let velocity = self.number_or(l, "velocity", f64::INFINITY)?;
                // A fixed joint's limit is ignored.
                if velocity < 0.0 && kind != JointKind::Fixed {
                    return Err(self.invalid(
                        l,
                        &format!("a non-negative `velocity` limit, found {velocity}"),
                    ));
                }
                // velocity="0" is what URDF exporters write for a limit not given: no limit.
                let velocity = if velocity == 0.0 {
                    f64::INFINITY
                } else {
                    velocity
                };
                let effort = self.number_or(l, "effort", f64::INFINITY)?;
                if effort < 0.0 {
                    return Err(
                        self.invalid(l, &format!("a non-negative `effort`, found {effort}"))
                    );
                }
                Some(Limit {
                    lower,
                    upper,
                    effort,
                    velocity,
                })
            }
            None => None,
        };
        Ok(Joint {
            name,
            kind,
            parent,
            child,
            origin,
            axis,
            limit,
        })
    }
}

fn parse_finite(text: &str) -> Option<f64> {
    text.trim().parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LWR4: &str = include_str!("../../../robots/lwr4.urdf");

    fn two_links(joint: &str) -> String {
        format!(
            "<robot name=\"r\">\n  <link name=\"a\"/>\n  <link name=\"b\"/>\n{joint}\n</robot>\n"
        )
    }

    #[test]
    fn lwr4_has_seven_revolute_joints_and_a_fixed_flange() {
        let robot = parse_urdf(LWR4).unwrap();
        let kinds: Vec<JointKind> = robot.joints.iter().map(|j| j.kind).collect();
        assert_eq!(kinds[..7], [JointKind::Revolute; 7]);
        assert_eq!(kinds[7], JointKind::Fixed);
        assert_eq!(robot.root_links(), ["link_0"]);
        assert_eq!(robot.leaf_links(), ["flange"]);
        let mass: f64 = robot
            .links
            .iter()
            .filter_map(|l| l.inertial.as_ref())
            .map(|i| i.mass)
            .sum();
        assert!((mass - 16.0).abs() < 0.5, "total mass {mass}");
        for link in robot.links.iter().filter(|l| l.name != "flange") {
            assert!(
                !link.collisions.is_empty(),
                "{} has no collision geometry",
                link.name
            );
        }
    }

    #[test]
    fn lwr4_limits_are_the_lwr4_ones_in_radians() {
        let robot = parse_urdf(LWR4).unwrap();
        let deg = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0];
        let vel_deg = [110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0];
        for (i, j) in robot.joints.iter().take(7).enumerate() {
            let l = j.limit.unwrap();
            assert!((l.upper - f64::to_radians(deg[i])).abs() < 1e-15);
            assert_eq!(l.lower, -l.upper);
            assert!((l.velocity - f64::to_radians(vel_deg[i])).abs() < 1e-15);
        }
    }

    #[test]
    fn rpy_is_fixed_axis_roll_then_pitch_then_yaw() {
        let text = two_links(
            r#"<joint name="j" type="fixed"><parent link="a"/><child link="b"/>
               <origin xyz="1 2 3" rpy="0.3 -0.2 0.7"/></joint>"#,
        );
        let robot = parse_urdf(&text).unwrap();
        let r = robot.joints[0].origin.rotation.to_rotation_matrix();
        let expected = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 0.7)
            * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -0.2)
            * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        assert!((r.matrix() - expected.matrix()).norm() < 1e-15);
        assert_eq!(
            robot.joints[0].origin.translation.vector,
            Vector3::new(1.0, 2.0, 3.0)
        );
        assert_eq!(robot.joints[0].axis, Vector3::x_axis());
    }

    #[test]
    fn malformed_xml_reports_line_and_column() {
        let err = parse_urdf("<robot name=\"r\">\n  <link name=\"a\">\n</robot>").unwrap_err();
        assert!(matches!(err, UrdfError::Xml { line: 3, .. }), "{err}");
    }

    #[test]
    fn floating_and_planar_joints_are_errors_naming_joint_and_line() {
        for kind in ["floating", "planar"] {
            let text = two_links(&format!(
                "  <joint name=\"free\" type=\"{kind}\"><parent link=\"a\"/><child link=\"b\"/></joint>"
            ));
            let err = parse_urdf(&text).unwrap_err();
            match &err {
                UrdfError::UnsupportedJoint {
                    line,
                    joint,
                    kind: k,
                    ..
                } => {
                    assert_eq!((*line, joint.as_str(), k.as_str()), (4, "free", kind));
                }
                other => panic!("unexpected {other}"),
            }
            assert!(err.to_string().contains("line 4"), "{err}");
        }
    }

    #[test]
    fn bad_number_names_attribute_and_position() {
        let text = two_links(
            "  <joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\n    <origin xyz=\"0 0 x\"/></joint>",
        );
        let err = parse_urdf(&text).unwrap_err();
        assert_eq!(err.position(), Some((5, 5)), "{err}");
        assert!(err.to_string().contains("xyz"), "{err}");
    }

    #[test]
    fn joint_naming_an_unknown_link_is_an_error() {
        let text = two_links(
            "  <joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"c\"/></joint>",
        );
        let err = parse_urdf(&text).unwrap_err();
        assert!(err.to_string().contains("`c`"), "{err}");
    }

    #[test]
    fn link_with_two_parent_joints_is_an_error() {
        let text = "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\
            <joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"c\"/></joint>\
            <joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint></robot>";
        let err = parse_urdf(text).unwrap_err();
        assert!(err.to_string().contains("also the child"), "{err}");
    }

    #[test]
    fn an_axis_on_a_fixed_joint_is_ignored_as_urdfdom_does() {
        for axis in ["0 0 0", "nan 1 0", "1 2"] {
            let text = two_links(&format!(
                "  <joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"{axis}\"/></joint>"
            ));
            let robot = parse_urdf(&text).unwrap_or_else(|e| panic!("{axis}: {e}"));
            assert_eq!(robot.joints[0].kind, JointKind::Fixed);
        }
    }

    #[test]
    fn zero_axis_is_an_error() {
        let text = two_links(
            "  <joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 0\"/></joint>",
        );
        assert!(parse_urdf(&text).is_err());
    }

    #[test]
    fn limits_and_masses_that_make_no_sense_are_refused_at_their_line_and_negative_moments_told() {
        let joint = |limit: &str| {
            two_links(&format!(
                "  <joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\n    {limit}</joint>"
            ))
        };
        for (limit, expected) in [
            (
                r#"<limit lower="-1" upper="1" velocity="-1"/>"#,
                "non-negative `velocity`",
            ),
            (
                r#"<limit lower="1" upper="-1" velocity="1"/>"#,
                "lower <= upper",
            ),
            (
                r#"<limit lower="-1" upper="1" velocity="1" effort="-5"/>"#,
                "effort",
            ),
        ] {
            let err = parse_urdf(&joint(limit)).unwrap_err();
            assert_eq!(err.position(), Some((5, 5)), "{limit}: {err}");
            assert!(err.to_string().contains(expected), "{limit}: {err}");
        }
        let link = |inertial: &str| {
            format!(
                "<robot name=\"r\">\n  <link name=\"a\">\n    <inertial>{inertial}</inertial>\n  </link>\n</robot>"
            )
        };
        let bad_mass = link(r#"<mass value="-1"/><inertia ixx="1" iyy="1" izz="1"/>"#);
        let err = parse_urdf(&bad_mass).unwrap_err();
        assert_eq!(err.position().map(|p| p.0), Some(3), "{err}");
        // A negative principal moment (an off-diagonal larger than the diagonal, a negative
        // diagonal) parses, and is told by `negative_moment`; the physics arm refuses it on a
        // body it simulates (crates/sim, tests/bad_inputs.rs).
        for (inertia, lowest) in [
            (r#"<inertia ixx="1" ixy="2" iyy="1" izz="1"/>"#, -1.0),
            (r#"<inertia ixx="-1" iyy="1" izz="1"/>"#, -1.0),
        ] {
            let text = link(&format!(r#"<mass value="2"/>{inertia}"#));
            let robot = parse_urdf(&text).unwrap_or_else(|e| panic!("{inertia}: {e}"));
            let moment = robot.links[0].inertial.as_ref().unwrap().negative_moment();
            assert!(
                moment.is_some_and(|m| (m - lowest).abs() < 1e-12),
                "{inertia}: {moment:?}"
            );
            let place = inertia_place(Path::new("r.urdf"), &text, "a");
            assert_eq!(place, "r.urdf:3:32", "{inertia}");
        }
        // Valid URDFs as they ship (the SO-101's and TALOS's arms, finger_edu): a massless
        // placeholder, a point mass, a thin rod with no moment about its axis.
        for inertial in [
            r#"<mass value="0"/><inertia ixx="0" iyy="0" izz="0"/>"#,
            r#"<mass value="0.1"/><inertia ixx="0" iyy="0" izz="0"/>"#,
            r#"<mass value="0.03"/><inertia ixx="0.00012" iyy="0.00012" izz="0"/>"#,
        ] {
            let robot = parse_urdf(&link(inertial)).unwrap_or_else(|e| panic!("{inertial}: {e}"));
            let moment = robot.links[0].inertial.as_ref().unwrap().negative_moment();
            assert_eq!(moment, None, "{inertial}");
        }
    }

    /// `velocity="0"`, as exporters write a limit they were not given, is no velocity limit
    /// (as the controller reads it) rather than a joint that may not move.
    #[test]
    fn a_zero_velocity_limit_is_no_limit() {
        let text = two_links(
            "  <joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\n    <limit lower=\"-1\" upper=\"1\" velocity=\"0\" effort=\"0\"/></joint>",
        );
        let robot = parse_urdf(&text).unwrap();
        let limit = robot.joints[0].limit.unwrap();
        assert_eq!(limit.velocity, f64::INFINITY);
        assert_eq!((limit.lower, limit.upper), (-1.0, 1.0));
    }

    #[test]
    fn located_errors_put_the_file_line_and_column_first() {
        let err = parse_urdf("<robot name=\"r\">\n  <link/>\n</robot>").unwrap_err();
        assert_eq!(
            err.located(Path::new("r.urdf")),
            "r.urdf:2:3: <link>: expected attribute `name`"
        );
        let text = two_links("");
        assert_eq!(
            element_place(Path::new("r.urdf"), &text, "link", "b"),
            "r.urdf:3:3"
        );
    }

    #[test]
    fn load_urdf_errors_name_the_file() {
        let missing = Path::new("/nonexistent/robot.urdf");
        let err = load_urdf(missing).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/robot.urdf"), "{err}");
    }
}
