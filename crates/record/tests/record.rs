//! The MCAP recorder, read back by an independent route: the `mcap` crate's reader, a
//! protobuf decoder driven only by the schema stored in the file, and (when installed) the
//! Python validator of `../shared/tools/mcap-check`.
//!
//! The run: the LWR4 of `robots/lwr4.urdf` driven by the real controller in a kinematic loop
//! (q += q_dot dt) among a ball, a moving cuboid and a capsule.

use control::ObstacleShape;
use control::{Controller, ControllerConfig, TickRecord, Trajectory};
use fixtures::{Field, Obstacle};
use foxglove::prost_types::{
    DescriptorProto, FileDescriptorSet, field_descriptor_proto::Label, field_descriptor_proto::Type,
};
use kinematics::{Chain, KinematicsData, Robot, forward_kinematics};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use prost::Message as _;
use record::{
    ObstacleGeometry, RecordError, RecordOptions, RecordStats, Recorder, RecordingSetup, RunEnd,
    TickFrame,
};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const DT: f64 = 0.005;
const TICKS: usize = 120;
const OFFSET_NS: u64 = 1_767_225_600_000_000_000; // 2026-01-01T00:00:00Z
const PER_TICK: [&str; 7] = [
    "/tf",
    "/joint_states",
    "/command",
    "/control/tasks",
    "/control/distances",
    "/control/priority",
    "/scene/desired",
];
const STATIC: [&str; 4] = [
    "/robot_description",
    "/scene/robot",
    "/scene/obstacles",
    "/scene/path",
];
use fixtures::Q0;

fn urdf_path() -> PathBuf {
    fixtures::lwr4_path()
}

fn out_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("record-{name}.mcap"))
}

/// An obstacle at `position` with roll-pitch-yaw `rpy`, translating at `velocity`.
fn obstacle(name: &str, shape: ObstacleShape, position: [f64; 3], rpy: [f64; 3]) -> Obstacle {
    Obstacle {
        name: name.into(),
        shape,
        pose: Isometry3::from_parts(
            Translation3::from(Vector3::from(position)),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        ),
        velocity: Vector3::zeros(),
    }
}

fn obstacles() -> Vec<Obstacle> {
    let mut moving = obstacle(
        "crate",
        ObstacleShape::Cuboid {
            half_extents: [0.05, 0.08, 0.03],
        },
        [0.3, -0.4, 0.5],
        [0.0, 0.0, 0.3],
    );
    moving.velocity = Vector3::new(0.0, 0.1, 0.0);
    vec![
        obstacle(
            "ball",
            ObstacleShape::Ball { radius: 0.04 },
            [0.48, 0.06, 0.63],
            [0.0; 3],
        ),
        moving,
        obstacle(
            "post",
            ObstacleShape::Capsule {
                radius: 0.03,
                half_height: 0.2,
            },
            [-0.4, 0.3, 0.4],
            [0.2, 0.0, 0.0],
        ),
    ]
}

/// What the run fed the recorder, to compare the file with.
struct Run {
    stats: RecordStats,
    times: Vec<f64>,
    q: Vec<Vec<f64>>,
    records: Vec<TickRecord>,
    obstacle_poses: Vec<Vec<Isometry3<f64>>>,
    chain: Chain,
}

fn record_run(path: &Path, end: RunEnd) -> Run {
    record_run_edited(path, end, &RecordOptions::default(), |_, _| {})
}

/// [`record_run`] with `options`, each tick's record passed through `edit` (with the tick's
/// index) before it is logged.
fn record_run_edited(
    path: &Path,
    end: RunEnd,
    options: &RecordOptions,
    edit: fn(usize, &mut TickRecord),
) -> Run {
    let urdf_text = std::fs::read_to_string(urdf_path()).unwrap();
    let robot: Robot = kinematics::parse_urdf(&urdf_text).unwrap();
    let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
    let trajectory = fixtures::level_circle(&chain, &Q0, DT * TICKS as f64);
    let config = ControllerConfig {
        dt: DT,
        ..Default::default()
    };
    let (critical, dangerous) = (config.critical, config.dangerous);
    let mut controller = Controller::new(chain.clone(), config, trajectory.clone()).unwrap();
    let specs = obstacles();
    let geometry: Vec<ObstacleGeometry> = specs
        .iter()
        .map(|o| ObstacleGeometry {
            name: o.name.clone(),
            shape: o.shape.clone(),
        })
        .collect();
    let mut set = Field::new(specs.clone());
    let path_points = trajectory.polyline(64);
    let metadata = vec![
        ("solver".to_string(), "tpm".to_string()),
        ("policy".to_string(), "always".to_string()),
    ];
    let setup = RecordingSetup {
        robot: &robot,
        urdf_text: &urdf_text,
        chain: &chain,
        obstacles: &geometry,
        path: &path_points,
        critical,
        dangerous,
        scene_text: "# a test scene\n",
        metadata: &metadata,
        start_offset_ns: OFFSET_NS,
    };
    let mut recorder = Recorder::create_with(path, &setup, options).unwrap();
    let mut run = Run {
        stats: RecordStats {
            messages: 0,
            ticks: 0,
            bytes: 0,
            chunks: 0,
            t_end: 0.0,
            skipped_meshes: 0,
        },
        times: Vec::new(),
        q: Vec::new(),
        records: Vec::new(),
        obstacle_poses: Vec::new(),
        chain: chain.clone(),
    };
    let mut q = Q0.to_vec();
    let mut qdot_measured = vec![0.0; 7];
    for k in 0..TICKS {
        let t = k as f64 * DT;
        set.set_time(t);
        let poses: Vec<Isometry3<f64>> = (0..specs.len()).map(|i| set.pose(i)).collect();
        let mut record = controller.step(t, &q, &set).unwrap().clone();
        edit(k, &mut record);
        let applied: Vec<f64> = record.qdot_cmd.iter().map(|v| 0.99 * v).collect();
        recorder
            .log_tick(&TickFrame {
                t,
                q: &q,
                qdot_measured: &qdot_measured,
                qdot_applied: &applied,
                kinematics: controller.kinematics(),
                obstacle_poses: &poses,
                record: &record,
            })
            .unwrap();
        run.times.push(t);
        run.q.push(q.clone());
        run.obstacle_poses.push(poses);
        for (qi, v) in q.iter_mut().zip(&applied) {
            *qi += v * DT;
        }
        qdot_measured = applied;
        run.records.push(record);
    }
    run.stats = recorder.finish_with(end).unwrap();
    run
}

// ---- an independent protobuf reader, driven by the FileDescriptorSet in the file ----------

#[derive(Clone, Debug)]
enum Value {
    Int(u64),
    F64(f64),
    Bytes(Vec<u8>),
    Msg(Dyn),
}

/// A decoded message: field name -> values in wire order (repeated fields have several).
#[derive(Clone, Debug, Default)]
struct Dyn {
    type_name: String,
    fields: BTreeMap<String, Vec<Value>>,
}

impl Dyn {
    fn all(&self, name: &str) -> &[Value] {
        self.fields.get(name).map_or(&[], |v| v.as_slice())
    }
    fn f64(&self, name: &str) -> f64 {
        match self.all(name).last() {
            Some(Value::F64(x)) => *x,
            None => 0.0,
            v => panic!("{name}: not a double: {v:?}"),
        }
    }
    fn opt_f64(&self, name: &str) -> Option<f64> {
        self.fields.contains_key(name).then(|| self.f64(name))
    }
    fn f64s(&self, name: &str) -> Vec<f64> {
        self.all(name)
            .iter()
            .map(|v| match v {
                Value::F64(x) => *x,
                v => panic!("{name}: not a double: {v:?}"),
            })
            .collect()
    }
    fn int(&self, name: &str) -> u64 {
        match self.all(name).last() {
            Some(Value::Int(x)) => *x,
            None => 0,
            v => panic!("{name}: not an integer: {v:?}"),
        }
    }
    fn bools(&self, name: &str) -> Vec<bool> {
        self.all(name)
            .iter()
            .map(|v| matches!(v, Value::Int(1)))
            .collect()
    }
    fn string(&self, name: &str) -> String {
        match self.all(name).last() {
            Some(Value::Bytes(b)) => String::from_utf8(b.clone()).unwrap(),
            None => String::new(),
            v => panic!("{name}: not a string: {v:?}"),
        }
    }
    fn strings(&self, name: &str) -> Vec<String> {
        self.all(name)
            .iter()
            .map(|v| match v {
                Value::Bytes(b) => String::from_utf8(b.clone()).unwrap(),
                v => panic!("{name}: not a string: {v:?}"),
            })
            .collect()
    }
    fn msg(&self, name: &str) -> Dyn {
        match self.all(name).last() {
            Some(Value::Msg(m)) => m.clone(),
            None => Dyn::default(),
            v => panic!("{name}: not a message: {v:?}"),
        }
    }
    fn msgs(&self, name: &str) -> Vec<Dyn> {
        self.all(name)
            .iter()
            .map(|v| match v {
                Value::Msg(m) => m.clone(),
                v => panic!("{name}: not a message: {v:?}"),
            })
            .collect()
    }
    fn vec3(&self, name: &str) -> Vector3<f64> {
        let m = self.msg(name);
        Vector3::new(m.f64("x"), m.f64("y"), m.f64("z"))
    }
    /// Every `google.protobuf.Timestamp` in the message tree, as ns.
    fn timestamps(&self, out: &mut Vec<u64>) {
        if self.type_name == ".google.protobuf.Timestamp" {
            out.push(self.int("seconds") * 1_000_000_000 + self.int("nanos"));
            return;
        }
        for values in self.fields.values() {
            for v in values {
                if let Value::Msg(m) = v {
                    m.timestamps(out);
                }
            }
        }
    }
}

/// Message types by full name (".pkg.Type", nested ".pkg.Type.Inner").
struct Pool(HashMap<String, DescriptorProto>);

impl Pool {
    fn new(schema: &[u8]) -> Pool {
        fn add(map: &mut HashMap<String, DescriptorProto>, prefix: &str, d: &DescriptorProto) {
            let name = format!("{prefix}.{}", d.name());
            for n in &d.nested_type {
                add(map, &name, n);
            }
            map.insert(name, d.clone());
        }
        let set = FileDescriptorSet::decode(schema).expect("schema is a FileDescriptorSet");
        let mut map = HashMap::new();
        for f in &set.file {
            let prefix = if f.package().is_empty() {
                String::new()
            } else {
                format!(".{}", f.package())
            };
            for d in &f.message_type {
                add(&mut map, &prefix, d);
            }
        }
        Pool(map)
    }

    /// Protobuf name resolution: absolute (".a.B") as is; relative names from the innermost
    /// enclosing scope outwards.
    fn resolve(&self, scope: &str, name: &str) -> Result<String, String> {
        if name.starts_with('.') {
            return Ok(name.to_string());
        }
        let mut scope = scope;
        loop {
            let candidate = format!("{scope}.{name}");
            if self.0.contains_key(&candidate) {
                return Ok(candidate);
            }
            match scope.rfind('.') {
                Some(i) => scope = &scope[..i],
                None => return Err(format!("cannot resolve {name}")),
            }
        }
    }

    fn decode(&self, type_name: &str, mut buf: &[u8]) -> Result<Dyn, String> {
        let desc = self
            .0
            .get(type_name)
            .ok_or_else(|| format!("unknown type {type_name}"))?;
        let mut out = Dyn {
            type_name: type_name.to_string(),
            fields: BTreeMap::new(),
        };
        while !buf.is_empty() {
            let key = varint(&mut buf)?;
            let (number, wire) = ((key >> 3) as i32, key & 7);
            let field = desc
                .field
                .iter()
                .find(|f| f.number() == number)
                .ok_or_else(|| format!("{type_name}: unknown field {number}"))?;
            let ty = field.r#type();
            let values = out.fields.entry(field.name().to_string()).or_default();
            let scalar_wire = match ty {
                Type::Double | Type::Fixed64 | Type::Sfixed64 => 1,
                Type::Float | Type::Fixed32 | Type::Sfixed32 => 5,
                Type::String | Type::Bytes | Type::Message => 2,
                _ => 0,
            };
            let packed = wire == 2 && scalar_wire != 2 && field.label() == Label::Repeated;
            if wire != scalar_wire && !packed {
                return Err(format!(
                    "{type_name}.{}: wire type {wire}, schema wants {scalar_wire}",
                    field.name()
                ));
            }
            let one = |b: &mut &[u8]| -> Result<Value, String> {
                Ok(match scalar_wire {
                    0 if matches!(ty, Type::Sint32 | Type::Sint64) => {
                        let z = varint(b)?;
                        Value::Int(((z >> 1) as i64 ^ -((z & 1) as i64)) as u64)
                    }
                    0 => Value::Int(varint(b)?),
                    1 => Value::F64(f64::from_le_bytes(take(b, 8)?.try_into().unwrap())),
                    5 => Value::Int(u32::from_le_bytes(take(b, 4)?.try_into().unwrap()).into()),
                    _ => {
                        let len = varint(b)? as usize;
                        let bytes = take(b, len)?;
                        if ty == Type::Message {
                            Value::Msg(
                                self.decode(&self.resolve(type_name, field.type_name())?, bytes)?,
                            )
                        } else {
                            Value::Bytes(bytes.to_vec())
                        }
                    }
                })
            };
            if packed {
                let len = varint(&mut buf)? as usize;
                let mut inner = take(&mut buf, len)?;
                while !inner.is_empty() {
                    values.push(one(&mut inner)?);
                }
            } else {
                values.push(one(&mut buf)?);
            }
        }
        Ok(out)
    }
}

fn varint(b: &mut &[u8]) -> Result<u64, String> {
    let mut x = 0u64;
    for shift in (0..64).step_by(7) {
        let (&byte, rest) = b.split_first().ok_or("truncated varint")?;
        *b = rest;
        x |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Ok(x);
        }
    }
    Err("varint too long".into())
}

fn take<'a>(b: &mut &'a [u8], n: usize) -> Result<&'a [u8], String> {
    if b.len() < n {
        return Err(format!("truncated: need {n}, have {}", b.len()));
    }
    let (head, rest) = b.split_at(n);
    *b = rest;
    Ok(head)
}

/// Every message of the file, decoded: (topic, log time, publish time, message).
fn read_all(path: &Path) -> Vec<(String, u64, u64, Dyn)> {
    let bytes = std::fs::read(path).unwrap();
    let mut pools: HashMap<u16, Pool> = HashMap::new();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "protobuf", "{}", m.channel.topic);
        assert_eq!(m.channel.message_encoding, "protobuf");
        let pool = pools
            .entry(m.channel.id)
            .or_insert_with(|| Pool::new(&schema.data));
        let msg = pool
            .decode(&format!(".{}", schema.name), &m.data)
            .unwrap_or_else(|e| panic!("{} @ {}: {e}", m.channel.topic, m.log_time));
        out.push((m.channel.topic.clone(), m.log_time, m.publish_time, msg));
    }
    out
}

fn by_topic(all: &[(String, u64, u64, Dyn)], topic: &str) -> Vec<(u64, Dyn)> {
    all.iter()
        .filter(|(t, ..)| t == topic)
        .map(|(_, lt, _, m)| (*lt, m.clone()))
        .collect()
}

fn ns(t: f64) -> u64 {
    OFFSET_NS + (t * 1e9).round() as u64
}

// ---- the tests ------------------------------------------------------------------------------

/// The LWR4 with no obstacles and no path, for the tests of the recorder's edges.
struct Bare {
    urdf_text: String,
    robot: Robot,
    chain: Chain,
}

impl Bare {
    fn load() -> Bare {
        let urdf_text = std::fs::read_to_string(urdf_path()).unwrap();
        let robot = kinematics::parse_urdf(&urdf_text).unwrap();
        let chain = Chain::from_robot(&robot, "link_0", "flange").unwrap();
        Bare {
            urdf_text,
            robot,
            chain,
        }
    }

    fn setup(&self) -> RecordingSetup<'_> {
        RecordingSetup {
            robot: &self.robot,
            urdf_text: &self.urdf_text,
            chain: &self.chain,
            obstacles: &[],
            path: &[],
            critical: 0.1,
            dangerous: 0.2,
            scene_text: "",
            metadata: &[],
            start_offset_ns: OFFSET_NS,
        }
    }

    /// A controller holding a point, stepped once at q0 with no obstacle.
    fn stepped_controller(&self) -> Controller {
        let trajectory = Trajectory::Hold {
            at: Point3::new(0.4, 0.0, 0.6),
        };
        let mut controller =
            Controller::new(self.chain.clone(), ControllerConfig::default(), trajectory).unwrap();
        controller.step(0.0, &Q0, &Field::new(Vec::new())).unwrap();
        controller
    }
}

#[test]
fn every_per_tick_topic_has_one_message_per_tick_and_static_topics_one() {
    let path = out_path("counts");
    let run = record_run(&path, RunEnd::Completed);
    let all = read_all(&path);
    for topic in PER_TICK {
        assert_eq!(by_topic(&all, topic).len(), TICKS, "{topic}");
    }
    for topic in STATIC {
        assert_eq!(by_topic(&all, topic).len(), 1, "{topic}");
    }
    assert_eq!(all.len() as u64, run.stats.messages);
    assert_eq!(run.stats.ticks, TICKS as u64);
    assert_eq!(run.stats.bytes, std::fs::metadata(&path).unwrap().len());

    // The summary agrees (chunk indexes present: the file is seekable).
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, all.len() as u64);
    assert!(!summary.chunk_indexes.is_empty());
    assert!(
        summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd")
    );
}

#[test]
fn log_times_and_every_timestamp_are_the_simulation_clock_plus_the_offset() {
    let path = out_path("clock");
    let run = record_run(&path, RunEnd::Completed);
    let all = read_all(&path);
    for topic in PER_TICK {
        let msgs = by_topic(&all, topic);
        for ((lt, _), &t) in msgs.iter().zip(&run.times) {
            assert_eq!(*lt, ns(t), "{topic} at t = {t}");
        }
    }
    for (topic, lt, pt, msg) in &all {
        assert_eq!(lt, pt, "{topic}: publish time");
        let mut stamps = Vec::new();
        msg.timestamps(&mut stamps);
        if topic != "/robot_description" {
            assert!(!stamps.is_empty(), "{topic} has no timestamp");
        }
        assert!(stamps.iter().all(|s| s == lt), "{topic} @ {lt}: {stamps:?}");
        if STATIC.contains(&topic.as_str()) {
            assert_eq!(*lt, OFFSET_NS, "{topic}");
        }
    }
}

/// Composing the logged transforms from `world` down the chain gives forward kinematics of the
/// logged joint positions; obstacle frames are their scene poses.
#[test]
fn tf_composes_to_the_forward_kinematics_of_the_logged_joint_states() {
    let path = out_path("tf");
    let run = record_run(&path, RunEnd::Completed);
    let all = read_all(&path);
    let tf = by_topic(&all, "/tf");
    let js = by_topic(&all, "/joint_states");
    let mut data = KinematicsData::new(&run.chain);
    let joint_names: Vec<&str> = run.chain.joints().iter().map(|j| j.name.as_str()).collect();
    for k in 0..TICKS {
        let joints = js[k].1.msgs("joints");
        let names: Vec<String> = joints.iter().map(|j| j.string("name")).collect();
        assert_eq!(names, joint_names);
        let q: Vec<f64> = joints.iter().map(|j| j.f64("position")).collect();
        assert_eq!(q, run.q[k]);
        forward_kinematics(&run.chain, &mut data, &q);

        let mut world: HashMap<String, Isometry3<f64>> = HashMap::new();
        world.insert("world".into(), Isometry3::identity());
        for t in tf[k].1.msgs("transforms") {
            let (tr, r) = (t.msg("translation"), t.msg("rotation"));
            let local = Isometry3::from_parts(
                Vector3::new(tr.f64("x"), tr.f64("y"), tr.f64("z")).into(),
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    r.f64("w"),
                    r.f64("x"),
                    r.f64("y"),
                    r.f64("z"),
                )),
            );
            let parent = world[&t.string("parent_frame_id")];
            world.insert(t.string("child_frame_id"), parent * local);
        }
        for f in run.chain.frames() {
            let want = data.frame_pose(run.chain.frame(&f.name).unwrap());
            let got = world[&f.name];
            assert!(
                (got.to_homogeneous() - want.to_homogeneous()).abs().max() < 1e-12,
                "tick {k}, {}",
                f.name
            );
        }
        for (o, want) in obstacles().iter().zip(&run.obstacle_poses[k]) {
            let got = world[&format!("obstacle/{}", o.name)];
            assert!((got.to_homogeneous() - want.to_homogeneous()).abs().max() < 1e-12);
        }
    }
    // The crate moves: its frame follows its motion, 0.1 m/s along y.
    let first = run.obstacle_poses[0][1].translation.vector;
    let last = run.obstacle_poses[TICKS - 1][1].translation.vector;
    assert!(((last - first).y - 0.1 * run.times[TICKS - 1]).abs() < 1e-12);
}

#[test]
fn the_command_log_reads_each_ticks_measured_positions_from_joint_states() {
    let path = out_path("measured");
    let run = record_run(&path, RunEnd::Completed);
    let log = record::CommandLog::read(&path).unwrap();
    assert_eq!(log.t.len(), TICKS);
    // The positions the loop gave each tick, exactly, in /command's joint order.
    assert_eq!(log.measured_q.as_ref(), Some(&run.q));
    for (row, rec) in log.commanded.iter().zip(&run.records) {
        assert_eq!(row.as_slice(), rec.qdot_cmd.as_slice());
    }

    // Without /joint_states: no measured positions, the rest as before.
    let bytes = std::fs::read(&path).unwrap();
    let stripped = fixtures::mcap_without_topic(&bytes, "/joint_states");
    let bare = record::CommandLog::from_bytes(&path, &stripped).unwrap();
    assert_eq!(bare.measured_q, None);
    assert_eq!(
        record::CommandLog {
            measured_q: None,
            ..log
        },
        bare
    );
}

#[test]
fn control_topics_hold_the_tick_records() {
    let path = out_path("control");
    let run = record_run(&path, RunEnd::Completed);
    let all = read_all(&path);
    let tasks = by_topic(&all, "/control/tasks");
    let dist = by_topic(&all, "/control/distances");
    let prio = by_topic(&all, "/control/priority");
    let cmd = by_topic(&all, "/command");
    let mut changes = 0;
    for (k, rec) in run.records.iter().enumerate() {
        let logged = tasks[k].1.msgs("tasks");
        assert_eq!(logged.len(), rec.tasks.len());
        for (m, t) in logged.iter().zip(&rec.tasks) {
            assert_eq!(m.string("name"), t.name);
            assert_eq!(m.int("in_stack") == 1, t.in_stack);
            let rank = m.int("rank") as i64 as i32;
            assert_eq!(rank, t.rank.map_or(-1, |r| r as i32));
            assert_eq!(m.f64("error"), t.error);
            assert_eq!(m.f64("residual"), t.residual);
            assert_eq!(m.opt_f64("cost"), t.cost.is_finite().then_some(t.cost));
            assert_eq!(m.string("region"), t.region.as_str());
            assert_eq!(m.string("kind"), t.kind);
            assert_eq!(m.string("unit"), t.unit);
            let signals = m.msgs("signals");
            assert_eq!(signals.len(), t.signals.len());
            for (ms, s) in signals.iter().zip(&t.signals) {
                assert_eq!(ms.string("name"), s.name);
                assert_eq!(ms.f64s("values"), s.values);
            }
        }
        // The end-effector's logged signals give its error again: ||desired - position||.
        let ee = &logged[0].msgs("signals");
        assert_eq!(ee[0].string("name"), "position");
        assert_eq!(ee[1].string("name"), "desired");
        let (p, d) = (ee[0].f64s("values"), ee[1].f64s("values"));
        let gap = ((p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2) + (p[2] - d[2]).powi(2)).sqrt();
        assert!((gap - rec.tasks[0].error).abs() < 1e-15);

        let d = &dist[k].1;
        assert_eq!(d.f64("critical"), 0.1);
        assert_eq!(d.f64("dangerous"), 0.2);
        let points = d.msgs("points");
        assert_eq!(points.len(), rec.points.len());
        for (m, p) in points.iter().zip(&rec.points) {
            assert_eq!(m.string("name"), p.name);
            assert_eq!(m.opt_f64("distance"), Some(p.distance));
            let names = ["ball", "crate", "post"];
            assert_eq!(m.string("nearest"), names[p.nearest.unwrap()]);
            assert_eq!(m.string("region"), p.region.as_str());
            // Recompute the distance from the logged points (a second route).
            let gap = (m.vec3("position") - m.vec3("closest")).norm();
            assert!((gap - p.distance.abs()).abs() < 1e-9);
        }

        let pr = &prio[k].1;
        let order: Vec<String> = rec.order_names().map(str::to_string).collect();
        assert_eq!(pr.strings("order"), order);
        assert_eq!(pr.string("order_text"), order.join(" > "));
        assert_eq!(pr.int("order_changed") == 1, rec.order_changed);
        changes += usize::from(rec.order_changed);
        let f = rec.f().expect("TPM computes F");
        let rows = pr.msgs("f");
        assert_eq!(rows.len(), f.nrows());
        for (i, row) in rows.iter().enumerate() {
            let want: Vec<f64> = f.row(i).iter().copied().collect();
            assert_eq!(row.f64s("values"), want);
        }
        let row_tasks = pr.strings("row_tasks");
        assert_eq!(row_tasks.len(), f.nrows());

        let c = &cmd[k].1;
        let want: Vec<f64> = rec.qdot_cmd.iter().copied().collect();
        assert_eq!(c.f64s("commanded"), want);
        let applied: Vec<f64> = want.iter().map(|v| 0.99 * v).collect();
        assert_eq!(c.f64s("applied"), applied);
        assert_eq!(c.bools("position_limited"), rec.position_limited);
    }
    // The scene is built so the stack order changes at least once (a point enters a region).
    assert!(changes >= 1, "the test run never reorders the stack");
}

#[test]
fn static_scene_has_every_link_and_obstacle_with_both_shells() {
    let path = out_path("scene");
    let _run = record_run(&path, RunEnd::Completed);
    let all = read_all(&path);
    let robot = &by_topic(&all, "/scene/robot")[0].1;
    let ids: Vec<String> = robot
        .msgs("entities")
        .iter()
        .map(|e| e.string("id"))
        .collect();
    // lwr4.urdf: every link but the flange has geometry.
    let want: Vec<String> = (0..=7).map(|i| format!("link/link_{i}")).collect();
    assert_eq!(ids, want);
    for e in robot.msgs("entities") {
        assert_eq!(e.int("frame_locked"), 1);
        assert_eq!(format!("link/{}", e.string("frame_id")), e.string("id"));
        assert!(!e.msgs("cylinders").is_empty());
    }
    let obstacles = &by_topic(&all, "/scene/obstacles")[0].1;
    let ids: Vec<String> = obstacles
        .msgs("entities")
        .iter()
        .map(|e| e.string("id"))
        .collect();
    let mut want = Vec::new();
    for n in ["ball", "crate", "post"] {
        for suffix in ["", "/critical", "/dangerous"] {
            want.push(format!("obstacle/{n}{suffix}"));
        }
    }
    assert_eq!(ids, want);
    // The ball's shells are spheres of diameter 2 (r + D) and 2 (r + d).
    let e = obstacles.msgs("entities");
    assert!((e[1].msgs("spheres")[0].vec3("size").x - 2.0 * (0.04 + 0.1)).abs() < 1e-12);
    assert!((e[2].msgs("spheres")[0].vec3("size").x - 2.0 * (0.04 + 0.2)).abs() < 1e-12);
    let path_entity = &by_topic(&all, "/scene/path")[0].1.msgs("entities")[0];
    assert_eq!(path_entity.msgs("lines")[0].msgs("points").len(), 65);
    let urdf = by_topic(&all, "/robot_description")[0].1.string("data");
    assert_eq!(urdf, std::fs::read_to_string(urdf_path()).unwrap());
}

#[test]
fn two_identical_runs_give_byte_identical_files() {
    let (a, b) = (out_path("same-a"), out_path("same-b"));
    record_run(&a, RunEnd::Completed);
    record_run(&b, RunEnd::Completed);
    let (a, b) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(a == b, "the two recordings differ");
}

/// Records the run inline and on the writer thread, each tick's record through `edit`; asserts
/// the two files are byte-identical and returns the inline run.
fn assert_both_threads_write_the_same(name: &str, edit: fn(usize, &mut TickRecord)) -> Run {
    let (a, b) = (
        out_path(&format!("{name}-a")),
        out_path(&format!("{name}-b")),
    );
    let inline = RecordOptions {
        background: false,
        ..Default::default()
    };
    assert!(RecordOptions::default().background);
    let run = record_run_edited(&a, RunEnd::Completed, &inline, edit);
    record_run_edited(&b, RunEnd::Completed, &RecordOptions::default(), edit);
    let (a, b) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(a == b, "{name}: inline and background recordings differ");
    run
}

/// The writer thread changes where the bytes are written, not which.
#[test]
fn writing_on_the_callers_thread_gives_the_same_bytes_as_the_writer_thread() {
    assert_both_threads_write_the_same("thread", |_, _| {});
}

/// A tick without a desired point keeps the last tick's sphere on `/scene/desired`; the writer
/// thread's batches are filled out of order, so the sphere must follow the ticks, not the
/// batch: inline and background give the same bytes when the desired point comes and goes.
#[test]
fn a_desired_point_that_comes_and_goes_gives_the_same_bytes_on_both_threads() {
    let run = assert_both_threads_write_the_same("desired", |k, record| {
        if (k / 20) % 2 == 1 {
            for task in &mut record.tasks {
                task.signals.retain(|s| s.name != "desired");
            }
        }
    });
    let without = run
        .records
        .iter()
        .filter(|r| r.tasks.iter().all(|t| t.signal("desired").is_none()));
    assert_eq!(
        without.count(),
        TICKS / 2,
        "half the ticks have no desired point"
    );
}

/// The tasks' and points' names, kinds, units and signals are sent to the writer thread only
/// when they change: renamed tasks and signals, a unit of the same text at another address, a
/// point that comes and goes give the same bytes on both threads, and every tick's messages
/// carry that tick's names.
#[test]
fn names_that_change_from_tick_to_tick_are_logged_as_each_tick_has_them() {
    static UNIT: OnceLock<&'static str> = OnceLock::new();
    let run = assert_both_threads_write_the_same("layout", |k, record| {
        if (k / 7) % 2 == 1 {
            record.tasks[0].name = format!("renamed_{}", k / 7);
            record.tasks[1].signals[0].name = "renamed";
        }
        if (k / 11) % 3 == 1 {
            record.points.pop();
        }
        if (k / 13) % 2 == 1 {
            let unit = *UNIT.get_or_init(|| String::from("m").leak());
            record.tasks[0].unit = unit;
        }
    });
    let path = out_path("layout-a");
    let all = read_all(&path);
    let tasks = by_topic(&all, "/control/tasks");
    let dist = by_topic(&all, "/control/distances");
    let prio = by_topic(&all, "/control/priority");
    let mut renamed = 0;
    for (k, rec) in run.records.iter().enumerate() {
        let logged = tasks[k].1.msgs("tasks");
        assert_eq!(logged.len(), rec.tasks.len());
        for (m, t) in logged.iter().zip(&rec.tasks) {
            assert_eq!(m.string("name"), t.name, "tick {k}");
            assert_eq!(m.string("unit"), t.unit);
            let names: Vec<String> = m.msgs("signals").iter().map(|s| s.string("name")).collect();
            let want: Vec<&str> = t.signals.iter().map(|s| s.name).collect();
            assert_eq!(names, want, "tick {k}");
        }
        renamed += usize::from(rec.tasks[0].name.starts_with("renamed"));
        let points: Vec<String> = dist[k]
            .1
            .msgs("points")
            .iter()
            .map(|p| p.string("name"))
            .collect();
        let want: Vec<&str> = rec.points.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(points, want, "tick {k}");
        let order: Vec<String> = rec.order_names().map(str::to_string).collect();
        assert_eq!(prio[k].1.strings("order"), order, "tick {k}");
        let stack: Vec<String> = prio[k]
            .1
            .msgs("stack")
            .iter()
            .map(|e| e.string("name"))
            .collect();
        assert_eq!(stack, order, "tick {k}");
    }
    assert!(
        renamed > 0 && renamed < TICKS,
        "{renamed} of {TICKS} ticks renamed"
    );
}

#[test]
fn metadata_holds_the_setup_and_how_the_run_ended() {
    let path = out_path("interrupted");
    record_run(&path, RunEnd::Interrupted);
    let bytes = std::fs::read(&path).unwrap();
    let mut meta: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for rec in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = rec.unwrap() {
            meta.insert(m.name, m.metadata);
        }
    }
    assert_eq!(meta["run"]["solver"], "tpm");
    assert_eq!(meta["run"]["start_offset_ns"], OFFSET_NS.to_string());
    assert_eq!(meta["run"]["critical_distance"], "0.1");
    assert_eq!(meta["scene"]["text"], "# a test scene\n");
    assert_eq!(meta["run_end"]["status"], "interrupted");
    assert_eq!(meta["run_end"]["ticks"], TICKS.to_string());
}

#[test]
fn a_recorder_dropped_without_finish_leaves_a_finished_readable_file() {
    let path = out_path("dropped");
    // A log under the final name left by an earlier build would pass for this one's.
    let _ = std::fs::remove_file(&path);
    let bare = Bare::load();
    let setup = bare.setup();
    drop(Recorder::create(&path, &setup).unwrap());
    // Not closed by `finish`: the file keeps its `.part` name.
    assert!(!path.exists());
    let bytes = std::fs::read(record::part_path(&path)).unwrap();
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    let n = mcap::MessageStream::new(&bytes).unwrap().count();
    assert_eq!(n, 3); // robot description, robot, (empty) obstacles; no path
}

#[test]
fn log_tick_rejects_time_going_backwards_and_wrong_lengths() {
    let path = out_path("errors");
    let bare = Bare::load();
    let controller = bare.stepped_controller();
    let rec = controller.record().clone();
    let setup = bare.setup();
    let mut recorder = Recorder::create(&path, &setup).unwrap();
    static Q: [f64; 7] = Q0;
    let zeros = [0.0; 7];
    let tick = |t: f64, q: &'static [f64]| TickFrame {
        t,
        q,
        qdot_measured: &zeros,
        qdot_applied: &zeros,
        kinematics: controller.kinematics(),
        obstacle_poses: &[],
        record: &rec,
    };
    recorder.log_tick(&tick(0.5, &Q)).unwrap();
    assert!(matches!(
        recorder.log_tick(&tick(0.4, &Q)),
        Err(RecordError::Time { .. })
    ));
    assert!(matches!(
        recorder.log_tick(&tick(f64::NAN, &Q)),
        Err(RecordError::Time { .. })
    ));
    assert!(matches!(
        recorder.log_tick(&tick(0.6, &Q[..6])),
        Err(RecordError::Length {
            what: "q",
            expected: 7,
            got: 6
        })
    ));
    let stats = recorder.finish().unwrap();
    assert_eq!(stats.ticks, 1);
}

/// The independent Python validator (Foxglove's official schemas, JSON Schema, CRCs, indexes,
/// timestamps vs log time) in --strict mode. Skipped with a note when python3 or its packages
/// are missing; CI installs them.
#[test]
fn the_python_validator_accepts_the_log_in_strict_mode() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/tools/mcap-check/validate_mcap.py");
    let probe = std::process::Command::new("python3")
        .args([
            "-c",
            "import mcap, jsonschema, google.protobuf, foxglove_schemas_protobuf",
        ])
        .output();
    if !script.exists() || !probe.is_ok_and(|o| o.status.success()) {
        eprintln!(
            "note: skipped: {} or its Python packages are missing",
            script.display()
        );
        return;
    }
    let path = out_path("validator");
    record_run(&path, RunEnd::Completed);
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&path)
        .arg("--strict")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let verdict = stdout.lines().last().unwrap_or_default();
    assert!(
        out.status.success() && verdict.starts_with("OK"),
        "validator: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A full disk (Linux's /dev/full refuses every write) surfaces as an error from `create`,
/// `log_tick` or `finish`, with and without the writer thread; nothing panics.
#[test]
fn a_write_error_is_reported_not_lost() {
    let dev_full = Path::new("/dev/full");
    if !dev_full.exists() {
        eprintln!("note: skipped: no /dev/full");
        return;
    }
    // The log is written to `NAME.part`: make that /dev/full.
    let path = out_path("full");
    let _ = std::fs::remove_file(record::part_path(&path));
    std::os::unix::fs::symlink(dev_full, record::part_path(&path)).unwrap();
    let bare = Bare::load();
    let controller = bare.stepped_controller();
    let rec = controller.record().clone();
    let setup = bare.setup();
    for background in [false, true] {
        let options = RecordOptions {
            background,
            ..Default::default()
        };
        let mut recorder = match Recorder::create_with(&path, &setup, &options) {
            Ok(r) => r,
            Err(e) => {
                assert!(matches!(e, RecordError::Write { .. }), "{e}");
                continue;
            }
        };
        let zeros = [0.0; 7];
        let mut error = None;
        for k in 0..3000 {
            let tick = TickFrame {
                t: k as f64 * 1e-3,
                q: &Q0,
                qdot_measured: &zeros,
                qdot_applied: &zeros,
                kinematics: controller.kinematics(),
                obstacle_poses: &[],
                record: &rec,
            };
            if let Err(e) = recorder.log_tick(&tick) {
                error = Some(e);
                break;
            }
        }
        let error = match error {
            Some(e) => e,
            None => recorder
                .finish()
                .expect_err("writing to /dev/full succeeded"),
        };
        assert!(
            matches!(error, RecordError::Write { .. } | RecordError::Close { .. }),
            "background = {background}: {error}"
        );
    }
}

/// Every message path of `foxglove/layout.json` (plots, state transitions) names a topic of the
/// log and fields that its schema has; the 3D panel's topics exist and it follows `world`.
#[test]
fn the_shipped_layout_refers_only_to_recorded_topics_and_fields() {
    let path = out_path("layout");
    record_run(&path, RunEnd::Completed);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut by_topic: HashMap<String, (Pool, String)> = HashMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().unwrap();
        by_topic.insert(
            ch.topic.clone(),
            (Pool::new(&schema.data), format!(".{}", schema.name)),
        );
    }
    let layout_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../foxglove/layout.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(layout_path).unwrap()).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let mut checked = 0;
    for (id, config) in configs {
        if id.starts_with("3D!") {
            assert_eq!(config["followTf"], "world");
            for topic in config["topics"].as_object().unwrap().keys() {
                assert!(
                    by_topic.contains_key(topic),
                    "{id}: topic {topic} not in the log"
                );
            }
            continue;
        }
        // A table panel names one path; the plots and state transitions a list of them.
        let paths: Vec<&str> = match config["topicPath"].as_str() {
            Some(path) => vec![path],
            None => config["paths"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["value"].as_str().unwrap())
                .collect(),
        };
        for value in paths {
            let topic = by_topic
                .keys()
                .filter(|t| value.starts_with(t.as_str()) && value[t.len()..].starts_with('.'))
                .max_by_key(|t| t.len())
                .unwrap_or_else(|| panic!("{id}: no topic for {value}"));
            let (pool, root) = &by_topic[topic];
            // Drop slices and filters: `.points[:]{name=="elbow"}.distance` -> points.distance
            let mut fields = String::new();
            let mut depth = 0;
            for c in value[topic.len() + 1..].chars() {
                match c {
                    '[' | '{' => depth += 1,
                    ']' | '}' => depth -= 1,
                    _ if depth == 0 => fields.push(c),
                    _ => {}
                }
            }
            let mut ty = root.clone();
            let parts: Vec<&str> = fields.split('.').collect();
            for (k, name) in parts.iter().enumerate() {
                let desc = &pool.0[&ty];
                let field = desc
                    .field
                    .iter()
                    .find(|f| f.name() == *name)
                    .unwrap_or_else(|| panic!("{id}: {value}: {ty} has no field {name}"));
                if k + 1 < parts.len() {
                    assert_eq!(field.r#type(), Type::Message, "{id}: {value}: {name}");
                    ty = pool.resolve(&ty, field.type_name()).unwrap();
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} message paths checked");
}
