#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod messages;
pub mod read;
pub mod recover;
pub mod scene;
mod tick;
mod wire;

pub use control::TickFrame;
use control::{ObstacleShape, SinkError, TickSink};
use foxglove::Encode;
use foxglove::schemas::{
    FrameTransform, FrameTransforms, JointState, JointStates, Quaternion, SceneEntity, SceneUpdate,
    Timestamp, Vector3,
};
use kinematics::text::io_message;
use kinematics::{Chain, FrameId, Robot};
use mcap::records::MessageHeader;
use messages::{
    ControlDistances, ControlPoint, ControlPriority, ControlTasks, JointCommand, MatrixRow,
    RobotDescription, Signal, StackEntry, Task,
};
use nalgebra::{Isometry3, Point3};
pub use read::{CommandLog, ReadError};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use tick::{Layout, TickData};

/// Everything that does not change during a run, written once at t = 0.
pub struct RecordingSetup<'a> {
    /// The robot (link geometry for `/scene/robot`).
    pub robot: &'a Robot,
    /// The URDF text, logged on `/robot_description`.
    pub urdf_text: &'a str,
    /// The chain whose frames go on `/tf`.
    pub chain: &'a Chain,
    /// The obstacles, in the order of [`TickFrame::obstacle_poses`].
    pub obstacles: &'a [ObstacleGeometry],
    /// The desired path as a polyline, world frame.
    pub path: &'a [Point3<f64>],
    /// D, the critical distance (m): the inner translucent shell.
    pub critical: f64,
    /// d, the dangerous distance (m): the outer shell.
    pub dangerous: f64,
    /// The scene file's text, written as MCAP metadata `scene`.
    pub scene_text: &'a str,
    /// Written as MCAP metadata `run` (scene path, solver, policy, gains, version...).
    pub metadata: &'a [(String, String)],
    /// Log time of t = 0 (ns since the Unix epoch), so viewers do not show 1970.
    pub start_offset_ns: u64,
}

/// An obstacle as the log draws it: its name (its `/tf` frame is `obstacle/<name>`) and its
/// shape in that frame. Its world pose comes with every tick ([`TickFrame::obstacle_poses`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleGeometry {
    /// Its name.
    pub name: String,
    /// Its shape in its own frame.
    pub shape: ObstacleShape,
}

/// How the file is written. [`RecordOptions::default`] is what [`Recorder::create`] uses.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordOptions {
    /// Target uncompressed chunk size (bytes).
    pub chunk_size: u64,
    /// zstd level; 0 is zstd's default (3).
    pub compression_level: u32,
    /// zstd worker threads; 0 compresses on the caller's thread. Part of the output's
    /// determinism: the same value gives the same bytes.
    pub compression_threads: u32,
    /// zstd's window, a power of two (log2 of its bytes); 0 leaves zstd the level's own
    /// (512 KiB at level 1). The default, 20 (1 MiB), holds a whole default chunk, which zstd
    /// then compresses in one buffer, without its slower path for a window that wrapped.
    pub compression_window_log: u32,
    /// Encode, write and compress on a thread of the recorder's own, so `log_tick` only copies
    /// the tick's numbers (into batches recycled between the two threads). The bytes written
    /// are the same either way.
    pub background: bool,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            chunk_size: 1024 * 1024,
            compression_level: 1,
            compression_threads: 0,
            compression_window_log: 20,
            background: true,
        }
    }
}

/// How a recording ended, written as MCAP metadata `run_end` (`tpm recover` writes a fourth
/// status, `recovered`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunEnd {
    /// Ran to its end.
    Completed,
    /// Stopped by a signal (SIGINT, SIGTERM, SIGHUP).
    Interrupted,
    /// Stopped by an error, with its message.
    Failed(String),
}

impl RunEnd {
    /// The name in the `run_end` metadata: `completed`, `interrupted`, `failed`.
    pub fn as_str(&self) -> &str {
        match self {
            RunEnd::Completed => "completed",
            RunEnd::Interrupted => "interrupted",
            RunEnd::Failed(_) => "failed",
        }
    }
}

/// What [`Recorder::finish`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordStats {
    /// Messages on every topic, the static ones included.
    pub messages: u64,
    /// Ticks logged.
    pub ticks: u64,
    /// Size of the finished file.
    pub bytes: u64,
    /// zstd chunks in the file.
    pub chunks: u32,
    /// Simulation time of the last tick (0 without ticks).
    pub t_end: f64,
    /// URDF mesh geometries not drawn on `/scene/robot` (their files are not in the log).
    pub skipped_meshes: usize,
}

/// What can go wrong writing a log.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The file could not be created.
    #[error("{}: cannot create the log: {}", path.display(), io_message(source))]
    Create {
        /// The file.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{}: writing the log: {}", path.display(), mcap_message(source))]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed underneath.
        source: mcap::McapError,
    },
    /// Flushing or closing the file failed.
    #[error("{}: closing the log: {}", path.display(), io_message(source))]
    Close {
        /// The file.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
    /// An earlier error closed the log.
    #[error("the log was closed by an earlier write error")]
    Closed,
    /// The writer thread could not start.
    #[error("{path}: cannot start the writer thread: {source}")]
    Thread {
        /// The file.
        path: PathBuf,
        /// What failed underneath.
        source: std::io::Error,
    },
    /// A message could not be encoded. Not returned any more (messages are encoded into a
    /// growing buffer, which cannot run out of room); kept so matches on it still compile.
    #[error("{path}: encoding a message on {topic}: {message}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A tick earlier than the previous one, or not finite.
    #[error(
        "tick at t = {t} s: simulation time must be finite, >= 0 and not before the previous tick ({previous} s)"
    )]
    Time {
        /// Its time (s).
        t: f64,
        /// The previous tick's (s).
        previous: f64,
    },
    /// A log time beyond what MCAP timestamps hold.
    #[error("t = {t} s after the start offset {start_offset_ns} ns is beyond the year 2106")]
    TimeRange {
        /// Its time (s).
        t: f64,
        /// Log time of t = 0 (ns).
        start_offset_ns: u64,
    },
    /// A tick whose slices do not match the setup.
    #[error("{what} has {got} values, the recording expects {expected}")]
    Length {
        /// Which slice.
        what: &'static str,
        /// Values the setup implies.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

/// The I/O error inside an `mcap` error (a full disk says "no space left on device").
fn mcap_message(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io_message(io),
        e => e.to_string(),
    }
}

/// `NAME.mcap.part`: where a log is written until it is closed and renamed to `NAME.mcap`, so a
/// file under the final name is always complete.
pub fn part_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".part");
    PathBuf::from(name)
}

/// Creates (or truncates) [`part_path`] of `path`. `path` itself, replaced when the log is
/// closed, must be a regular file if it exists (never a device such as /dev/null).
fn create_part(path: &Path) -> Result<(PathBuf, File), RecordError> {
    if let Ok(m) = std::fs::metadata(path)
        && !m.is_file()
    {
        return Err(RecordError::Create {
            path: path.to_path_buf(),
            source: std::io::Error::other("it exists and is not a regular file"),
        });
    }
    let part = part_path(path);
    match File::create(&part) {
        Ok(file) => Ok((part, file)),
        Err(source) => Err(RecordError::Create { path: part, source }),
    }
}

const TOPIC_ROBOT_DESCRIPTION: &str = "/robot_description";
const TOPIC_SCENE_ROBOT: &str = "/scene/robot";
const TOPIC_SCENE_OBSTACLES: &str = "/scene/obstacles";
const TOPIC_SCENE_PATH: &str = "/scene/path";
const TOPIC_TF: &str = "/tf";
const TOPIC_JOINT_STATES: &str = "/joint_states";
const TOPIC_COMMAND: &str = "/command";
const TOPIC_TASKS: &str = "/control/tasks";
const TOPIC_DISTANCES: &str = "/control/distances";
const TOPIC_PRIORITY: &str = "/control/priority";
const TOPIC_DESIRED: &str = "/scene/desired";

/// The transforms of `/tf`, in the order `log_tick` fills them: world -> base (none when the
/// base is itself `world`), each chain link in its predecessor, the links off the chain in
/// their parents (constant), world -> each obstacle.
fn tf_layout(
    frame_names: &[String],
    root_is_world: bool,
    branches: &[kinematics::Branch],
    obstacle_names: &[String],
    stamp: Timestamp,
) -> Vec<FrameTransform> {
    let mut transforms =
        Vec::with_capacity(frame_names.len() + branches.len() + obstacle_names.len());
    let mut parent = WORLD_FRAME;
    for name in &frame_names[usize::from(root_is_world)..] {
        transforms.push(transform(parent, name));
        parent = name;
    }
    for b in branches {
        let mut tf = transform(&b.parent, &b.link);
        set_transform(&mut tf, stamp, &b.parent_from_link);
        transforms.push(tf);
    }
    for name in obstacle_names {
        transforms.push(transform(WORLD_FRAME, &scene::obstacle_frame(name)));
    }
    transforms
}

/// `/joint_states`: the chain's joints (set every tick), then the moving joints off the chain
/// at their rest position.
fn joint_states_layout(joint_names: &[String], branches: &[kinematics::Branch]) -> JointStates {
    let chain = joint_names.iter().map(|name| JointState {
        name: name.clone(),
        ..Default::default()
    });
    let off_chain = branches
        .iter()
        .filter(|b| b.kind != kinematics::JointKind::Fixed)
        .map(|b| JointState {
            name: b.joint.clone(),
            position: Some(b.position),
            velocity: Some(0.0),
            ..Default::default()
        });
    JointStates {
        timestamp: None,
        joints: chain.chain(off_chain).collect(),
    }
}

/// Largest `/scene/robot` message worth writing in one piece (bytes): embedded meshes beyond it
/// go into further messages, so no chunk exceeds the 4 MB Foxglove recommends.
const SCENE_MESSAGE_BUDGET: usize = 2 << 20;

/// `entities` in order, in groups whose encoded size stays within `budget` (an entity larger
/// than that alone in its group).
fn pack_entities(entities: Vec<SceneEntity>, budget: usize) -> Vec<Vec<SceneEntity>> {
    let mut groups: Vec<Vec<SceneEntity>> = vec![Vec::new()];
    let mut size = 0;
    for e in entities.into_iter().flat_map(|e| split_models(e, budget)) {
        let len = prost::Message::encoded_len(&e);
        let last = groups.last_mut().expect("never empty");
        if !last.is_empty() && size + len > budget {
            groups.push(vec![e]);
            size = len;
        } else {
            last.push(e);
            size += len;
        }
    }
    groups
}

/// `e` as it is, or, when its models together exceed `budget`, as several entities on the
/// same frame (ids `ID`, `ID/2`, ...) whose models each fit (the first keeps the primitives).
fn split_models(mut e: SceneEntity, budget: usize) -> Vec<SceneEntity> {
    if e.models.len() < 2 || prost::Message::encoded_len(&e) <= budget {
        return vec![e];
    }
    let models = std::mem::take(&mut e.models);
    let mut parts = vec![e];
    let mut size = 0;
    for m in models {
        let len = prost::Message::encoded_len(&m);
        let last = parts.last_mut().expect("never empty");
        if !last.models.is_empty() && size + len > budget {
            let mut next = SceneEntity {
                timestamp: last.timestamp,
                frame_id: last.frame_id.clone(),
                id: String::new(),
                frame_locked: last.frame_locked,
                ..Default::default()
            };
            next.id = format!("{}/{}", parts[0].id, parts.len() + 1);
            next.models.push(m);
            parts.push(next);
            size = len;
        } else {
            last.models.push(m);
            size += len;
        }
    }
    parts
}

/// The world frame, root of `/tf`.
pub const WORLD_FRAME: &str = "world";

/// The file and its bookkeeping, apart from the reused messages so both can be borrowed.
struct Out {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    buf: Vec<u8>,
    /// Next sequence number, by MCAP channel id.
    sequence: BTreeMap<u16, u32>,
    messages: u64,
}

impl Out {
    fn channel<T: Encode>(&mut self, topic: &str) -> Result<u16, RecordError> {
        let schema = T::get_schema().expect("every recorded type has a schema");
        let schema_id = self
            .writer
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .map_err(|source| self.write_error(source))?;
        let id = self
            .writer
            .add_channel(
                schema_id,
                topic,
                &T::get_message_encoding(),
                &BTreeMap::new(),
            )
            .map_err(|source| self.write_error(source))?;
        self.sequence.insert(id, 1);
        Ok(id)
    }

    fn write_error(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn log<T: prost::Message>(
        &mut self,
        channel: u16,
        msg: &T,
        log_time: u64,
    ) -> Result<(), RecordError> {
        // `encode_raw`, not `encode`: `encode` first walks the whole message for its length
        // only to compare it with the room left in the buffer, and a `Vec` grows as needed
        // (the nested messages' lengths are still computed, as the wire format needs them).
        // The bytes are the same.
        self.log_encoded(channel, log_time, |buf| {
            prost::Message::encode_raw(msg, buf)
        })
    }

    /// Writes the message `encode` appends to an empty buffer.
    fn log_encoded(
        &mut self,
        channel: u16,
        log_time: u64,
        encode: impl FnOnce(&mut Vec<u8>),
    ) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        encode(&mut buf);
        let written = self.write_message(channel, log_time, &buf);
        self.buf = buf;
        written
    }

    /// Writes one encoded message, numbering each channel's messages from 1.
    fn write_message(
        &mut self,
        channel: u16,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let sequence = self.sequence.get_mut(&channel).expect("channel added");
        let header = MessageHeader {
            channel_id: channel,
            sequence: *sequence,
            log_time,
            publish_time: log_time,
        };
        *sequence = sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| self.write_error(source))?;
        self.messages += 1;
        Ok(())
    }

    /// Encodes and writes one tick's messages, in the order of the per-tick topics.
    fn write_tick(&mut self, ch: &Channels, ns: u64, m: &Messages) -> Result<(), RecordError> {
        // `/tf` and the control topics by hand, the same bytes as prost's (`wire`).
        self.log_encoded(ch.tf, ns, |buf| wire::encode_frame_transforms(&m.tf, buf))?;
        self.log(ch.joint_states, &m.joint_states, ns)?;
        self.log(ch.command, &m.command, ns)?;
        self.log_encoded(ch.tasks, ns, |buf| {
            wire::encode_control_tasks(&m.tasks, buf)
        })?;
        self.log_encoded(ch.distances, ns, |buf| {
            wire::encode_control_distances(&m.distances, buf)
        })?;
        self.log_encoded(ch.priority, ns, |buf| {
            wire::encode_control_priority(&m.priority, buf)
        })?;
        self.log(ch.desired, &m.desired, ns)
    }

    fn metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata,
            })
            .map_err(|source| self.write_error(source))
    }
}

/// Ticks for the writer thread: each tick's numbers, copied on the caller's thread and turned
/// into messages on the writer's. The batches go back and forth between the two, so their
/// storage is reused.
struct Batch {
    ticks: Vec<TickData>,
    len: usize,
}

impl Batch {
    /// `slots` empty ticks (no storage until they are filled).
    fn new(slots: usize) -> Batch {
        Batch {
            ticks: (0..slots).map(|_| TickData::default()).collect(),
            len: 0,
        }
    }
}

/// Ticks handed to the writer thread at once (one wake-up per batch, not per tick).
const BATCH_TICKS: usize = 16;
/// Batches queued for the writer thread before `log_tick` waits for it.
const QUEUE_BATCHES: usize = 8;
/// Batches in all: the queue's, the one the writer thread writes and the one `log_tick` fills.
/// Once all exist, `log_tick` waits for the writer thread to give one back.
const POOL_BATCHES: usize = QUEUE_BATCHES + 2;

/// Where encoded ticks go: written on the caller's thread, or handed to a writer thread
/// through a bounded queue (the batches are recycled: memory stays bounded).
enum Sink {
    Inline(Box<Writer>),
    Background {
        full: mpsc::SyncSender<Batch>,
        free: mpsc::Receiver<Batch>,
        /// Batches made so far, at most [`POOL_BATCHES`].
        batches: usize,
        thread: std::thread::JoinHandle<(Writer, Result<(), RecordError>)>,
        failed: Arc<AtomicBool>,
    },
}

impl Sink {
    fn spawn(mut writer: Writer) -> Result<Sink, RecordError> {
        let path = writer.out.path.clone();
        let (full, full_rx) = mpsc::sync_channel::<Batch>(QUEUE_BATCHES);
        // Room for every batch: none is ever dropped, so `log_tick` can wait for one.
        let (free_tx, free) = mpsc::sync_channel::<Batch>(POOL_BATCHES);
        let failed = Arc::new(AtomicBool::new(false));
        let flag = failed.clone();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                let mut result = Ok(());
                for mut batch in full_rx {
                    if result.is_ok() {
                        let len = batch.len;
                        result = batch.ticks[..len]
                            .iter_mut()
                            .try_for_each(|d| writer.write_tick(d));
                        flag.store(result.is_err(), Ordering::Release);
                    }
                    // The receiver may be gone (recorder finishing); the batch is then freed.
                    let _ = free_tx.try_send(batch);
                }
                (writer, result)
            });
        // On failure the closure, and with it the writer, is dropped: the file is finished.
        let thread = thread.map_err(|source| RecordError::Thread { path, source })?;
        Ok(Sink::Background {
            full,
            free,
            batches: 1,
            thread,
            failed,
        })
    }

    /// Stops the writer thread (if any) once it has written everything queued.
    fn into_out(self) -> Result<Out, RecordError> {
        match self {
            Sink::Inline(writer) => Ok(writer.out),
            Sink::Background {
                full, free, thread, ..
            } => {
                drop(full);
                drop(free);
                let (writer, result) = thread.join().expect("the MCAP writer thread panicked");
                result.map(|()| writer.out)
            }
        }
    }
}

/// The bounded solve's saturated joints and task scales (`/command`, `/control/tasks`) and
/// the blend after a reordering (`/control/priority`); returns the messages for the rest.
fn bounded_solve<'a>(m: &'a mut Messages, d: &TickData) -> &'a mut Messages {
    let c = &mut m.command;
    c.saturated.clear();
    c.saturated.extend_from_slice(&d.saturated);
    let in_stack = d.tasks.iter().filter(|t| t.in_stack);
    c.min_task_scale = Some(in_stack.map(|t| t.scale).fold(1.0, f64::min));
    c.acceleration_scale = Some(d.acceleration_scale);
    m.tasks.tasks.resize_with(d.tasks.len(), Task::default);
    for (dst, src) in m.tasks.tasks.iter_mut().zip(&d.tasks) {
        dst.scale = src.scale;
    }
    m.priority.transition = d.transition;
    m
}

/// MCAP channel ids of the per-tick topics.
#[derive(Clone, Copy)]
struct Channels {
    tf: u16,
    joint_states: u16,
    command: u16,
    tasks: u16,
    distances: u16,
    priority: u16,
    desired: u16,
}

/// The per-tick messages, built once and updated in place (no allocation per tick once the
/// stack has reached its largest size).
#[derive(Default)]
struct Messages {
    tf: FrameTransforms,
    joint_states: JointStates,
    command: JointCommand,
    tasks: ControlTasks,
    distances: ControlDistances,
    priority: ControlPriority,
    desired: SceneUpdate,
}

/// The file and the per-tick messages built from each tick's numbers: the writer thread's (or,
/// inline, the caller's).
struct Writer {
    out: Out,
    channels: Channels,
    msgs: Messages,
    /// The layout of the last tick written.
    layout: Layout,
    /// The chain's base is itself named `world`: no world -> world transform.
    root_is_world: bool,
    /// Links off the chain (`kinematics::branches`), each a constant transform in its parent.
    branches: Vec<Isometry3<f64>>,
    obstacle_names: Vec<String>,
}

/// Writes one run to an MCAP file. Dropping it without [`Recorder::finish`] still closes the
/// file (the `mcap` writer finishes on drop), without the `run_end` metadata.
pub struct Recorder {
    /// The final name; the file is written to [`part_path`] of it until it is closed.
    path: PathBuf,
    /// `None` only while finishing.
    sink: Option<Sink>,
    /// The ticks filled for the writer thread (the inline sink's: one, written at once).
    batch: Batch,
    /// The layout of the last tick filled (none before the first).
    layout: Option<Layout>,
    frames: Vec<FrameId>,
    obstacles: usize,
    dof: usize,
    start_offset_ns: u64,
    ticks: u64,
    last_t: Option<f64>,
    skipped_meshes: usize,
}

/// The metadata (`run`, `scene`) and the topics written once at t = 0; the number of mesh
/// geometries left out of `/scene/robot`.
fn write_static(
    out: &mut Out,
    setup: &RecordingSetup,
    frame_names: &[String],
    stamp: Timestamp,
) -> Result<usize, RecordError> {
    let t0 = setup.start_offset_ns;
    let mut run = BTreeMap::new();
    for (k, v) in setup.metadata {
        run.insert(k.clone(), v.clone());
    }
    run.insert("start_offset_ns".into(), t0.to_string());
    run.insert("critical_distance".into(), format!("{}", setup.critical));
    run.insert("dangerous_distance".into(), format!("{}", setup.dangerous));
    run.insert(
        "recorder".into(),
        format!("sim {}", env!("CARGO_PKG_VERSION")),
    );
    out.metadata("run", run)?;
    out.metadata(
        "scene",
        BTreeMap::from([("text".to_string(), setup.scene_text.to_string())]),
    )?;

    let ch = out.channel::<RobotDescription>(TOPIC_ROBOT_DESCRIPTION)?;
    let urdf = RobotDescription {
        data: setup.urdf_text.to_string(),
    };
    out.log(ch, &urdf, t0)?;

    let branches = kinematics::branches(setup.robot, setup.chain);
    let drawn: Vec<String> = frame_names
        .iter()
        .cloned()
        .chain(branches.iter().map(|b| b.link.clone()))
        .collect();
    let (robot_entities, skipped_meshes) = scene::robot_entities(setup.robot, &drawn, stamp);
    let ch = out.channel::<SceneUpdate>(TOPIC_SCENE_ROBOT)?;
    for entities in pack_entities(robot_entities, SCENE_MESSAGE_BUDGET) {
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities,
        };
        out.log(ch, &update, t0)?;
    }

    let entities =
        scene::obstacle_entities(setup.obstacles, setup.critical, setup.dangerous, stamp);
    let ch = out.channel::<SceneUpdate>(TOPIC_SCENE_OBSTACLES)?;
    let update = SceneUpdate {
        deletions: Vec::new(),
        entities,
    };
    out.log(ch, &update, t0)?;

    if let Some(path_entity) = scene::path_entity(setup.path, stamp) {
        let ch = out.channel::<SceneUpdate>(TOPIC_SCENE_PATH)?;
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![path_entity],
        };
        out.log(ch, &update, t0)?;
    }
    Ok(skipped_meshes)
}

impl Messages {
    /// The per-tick messages with everything that never changes filled in.
    fn new(
        setup: &RecordingSetup,
        frame_names: &[String],
        root_is_world: bool,
        branches: &[kinematics::Branch],
        obstacle_names: &[String],
        stamp: Timestamp,
    ) -> Messages {
        let chain = setup.chain;
        let transforms = tf_layout(frame_names, root_is_world, branches, obstacle_names, stamp);
        let joint_names: Vec<String> = chain.joints().iter().map(|j| j.name.clone()).collect();
        let joint_states = joint_states_layout(&joint_names, branches);
        Messages {
            tf: FrameTransforms { transforms },
            joint_states,
            command: JointCommand {
                joint_names,
                ..Default::default()
            },
            tasks: ControlTasks::default(),
            distances: ControlDistances {
                critical: setup.critical,
                dangerous: setup.dangerous,
                ..Default::default()
            },
            priority: ControlPriority::default(),
            desired: SceneUpdate {
                deletions: Vec::new(),
                entities: vec![scene::desired_entity(stamp)],
            },
        }
    }
}

/// Log time of simulation time `t` (ns).
fn log_time(start_offset_ns: u64, t: f64) -> Option<u64> {
    let ns = (t * 1e9).round();
    if !(0.0..1.8e19).contains(&ns) {
        return None;
    }
    let ns = start_offset_ns.checked_add(ns as u64)?;
    (ns / 1_000_000_000 <= u64::from(u32::MAX)).then_some(ns)
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn set_transform(tf: &mut FrameTransform, stamp: Timestamp, iso: &Isometry3<f64>) {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    tf.timestamp = Some(stamp);
    tf.translation = Some(Vector3 {
        x: t.x,
        y: t.y,
        z: t.z,
    });
    tf.rotation = Some(Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    });
}

fn transform(parent: &str, child: &str) -> FrameTransform {
    FrameTransform {
        parent_frame_id: parent.to_string(),
        child_frame_id: child.to_string(),
        ..Default::default()
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), RecordError> {
    if expected == got {
        Ok(())
    } else {
        Err(RecordError::Length {
            what,
            expected,
            got,
        })
    }
}

/// `Some(x)` for a finite x.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Overwrites `dst` with `src`, reusing its storage.
fn set_str(dst: &mut String, src: &str) {
    if dst != src {
        dst.clear();
        dst.push_str(src);
    }
}

/// Overwrites `dst` with `src`, reusing their storage.
fn set_strings<'s>(dst: &mut Vec<String>, src: impl Iterator<Item = &'s str>) {
    let mut n = 0;
    for s in src {
        if n == dst.len() {
            dst.push(String::new());
        }
        dst[n].clear();
        dst[n].push_str(s);
        n += 1;
    }
    dst.truncate(n);
}

impl Recorder {
    /// Creates (or truncates) `path.part` with [`RecordOptions::default`] and writes the static
    /// topics and the metadata at t = 0. [`Recorder::finish`] renames it to `path`.
    pub fn create(path: &Path, setup: &RecordingSetup) -> Result<Recorder, RecordError> {
        Self::create_with(path, setup, &RecordOptions::default())
    }

    /// [`Recorder::create`] with explicit [`RecordOptions`].
    pub fn create_with(
        path: &Path,
        setup: &RecordingSetup,
        options: &RecordOptions,
    ) -> Result<Recorder, RecordError> {
        let (part, file) = create_part(path)?;
        let write_options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.compression_level)
            .compression_threads(options.compression_threads)
            .compression_window_log(options.compression_window_log)
            .chunk_size(Some(options.chunk_size))
            .library(format!(
                "tpm sim {} ({})",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ));
        let writer = write_options
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|source| RecordError::Write {
                path: part.clone(),
                source,
            })?;
        let mut out = Out {
            writer,
            path: part.clone(),
            buf: Vec::with_capacity(1 << 14),
            sequence: BTreeMap::new(),
            messages: 0,
        };

        let t0 = setup.start_offset_ns;
        if log_time(t0, 0.0).is_none() {
            return Err(RecordError::TimeRange {
                t: 0.0,
                start_offset_ns: t0,
            });
        }
        let stamp = timestamp(t0);
        let chain = setup.chain;
        let frame_names: Vec<String> = chain.frames().iter().map(|f| f.name.clone()).collect();
        let frames: Vec<FrameId> = frame_names
            .iter()
            .map(|n| chain.frame(n).expect("a chain frame is found by its name"))
            .collect();

        let skipped_meshes = write_static(&mut out, setup, &frame_names, stamp)?;

        let channels = Channels {
            tf: out.channel::<FrameTransforms>(TOPIC_TF)?,
            joint_states: out.channel::<JointStates>(TOPIC_JOINT_STATES)?,
            command: out.channel::<JointCommand>(TOPIC_COMMAND)?,
            tasks: out.channel::<ControlTasks>(TOPIC_TASKS)?,
            distances: out.channel::<ControlDistances>(TOPIC_DISTANCES)?,
            priority: out.channel::<ControlPriority>(TOPIC_PRIORITY)?,
            desired: out.channel::<SceneUpdate>(TOPIC_DESIRED)?,
        };

        let obstacle_names: Vec<String> = setup.obstacles.iter().map(|o| o.name.clone()).collect();
        let root_is_world = frame_names.first().is_some_and(|n| n == WORLD_FRAME);
        let branches = kinematics::branches(setup.robot, chain);
        let msgs = Messages::new(
            setup,
            &frame_names,
            root_is_world,
            &branches,
            &obstacle_names,
            stamp,
        );

        let obstacles = obstacle_names.len();
        let writer = Writer {
            out,
            channels,
            msgs,
            layout: Layout::default(),
            root_is_world,
            branches: branches.iter().map(|b| b.parent_from_link).collect(),
            obstacle_names,
        };
        let (sink, slots) = if options.background {
            (Sink::spawn(writer)?, BATCH_TICKS)
        } else {
            (Sink::Inline(Box::new(writer)), 1)
        };
        Ok(Recorder {
            path: path.to_path_buf(),
            sink: Some(sink),
            batch: Batch::new(slots),
            layout: None,
            frames,
            obstacles,
            dof: chain.dof(),
            start_offset_ns: t0,
            ticks: 0,
            last_t: None,
            skipped_meshes,
        })
    }

    /// Logs one message on every per-tick topic at log time `start_offset_ns + t`.
    pub fn log_tick(&mut self, tick: &TickFrame) -> Result<(), RecordError> {
        let previous = self.last_t.unwrap_or(0.0);
        if !(tick.t.is_finite() && tick.t >= previous) {
            return Err(RecordError::Time {
                t: tick.t,
                previous,
            });
        }
        let ns = log_time(self.start_offset_ns, tick.t).ok_or(RecordError::TimeRange {
            t: tick.t,
            start_offset_ns: self.start_offset_ns,
        })?;
        let rec = tick.record;
        check_len("q", self.dof, tick.q.len())?;
        check_len("qdot_measured", self.dof, tick.qdot_measured.len())?;
        check_len("qdot_applied", self.dof, tick.qdot_applied.len())?;
        check_len("qdot_cmd", self.dof, rec.qdot_cmd.len())?;
        check_len("qdot_solver", self.dof, rec.qdot_solver.len())?;
        check_len("obstacle_poses", self.obstacles, tick.obstacle_poses.len())?;
        self.last_t = Some(tick.t);
        // The next free slot of the batch (the inline sink's only one).
        let slot = &mut self.batch.ticks[self.batch.len];
        slot.fill(tick, ns, &self.frames, &mut self.layout);
        match self.sink.as_mut() {
            None => return Err(RecordError::Closed),
            Some(Sink::Inline(writer)) => writer.write_tick(slot)?,
            Some(Sink::Background { .. }) => self.batch.len += 1,
        }
        self.submit(false)?;
        self.ticks += 1;
        Ok(())
    }

    /// Once the batch holds [`BATCH_TICKS`] ticks (or when `flush`), queues it for the writer
    /// thread, waiting while the queue is full or, once [`POOL_BATCHES`] exist, until the
    /// thread gives one back (the inline sink has written its tick already). A write error of
    /// the thread is returned by a later tick.
    fn submit(&mut self, flush: bool) -> Result<(), RecordError> {
        match self.sink.as_mut() {
            None => return Err(RecordError::Closed),
            Some(Sink::Inline(_)) => return Ok(()),
            Some(Sink::Background {
                full,
                free,
                batches,
                failed,
                ..
            }) => {
                if !failed.load(Ordering::Acquire) {
                    let len = self.batch.len;
                    if len == 0 || (!flush && len < BATCH_TICKS) {
                        return Ok(());
                    }
                    // After the last batch (`flush`) no tick comes: an empty one stands in.
                    let next = if flush {
                        Ok(Batch::new(0))
                    } else {
                        free.try_recv().or_else(|_| {
                            if *batches < POOL_BATCHES {
                                *batches += 1;
                                Ok(Batch::new(BATCH_TICKS))
                            } else {
                                free.recv()
                            }
                        })
                    };
                    if let Ok(mut next) = next {
                        next.len = 0;
                        let batch = std::mem::replace(&mut self.batch, next);
                        if full.send(batch).is_ok() {
                            return Ok(());
                        }
                    }
                }
            }
        }
        // The thread stopped on a write error: return it. The writer is dropped with the
        // thread, which finishes what the file can still take; later calls return `Closed`.
        self.sink
            .take()
            .expect("matched Some above")
            .into_out()
            .and(Err(RecordError::Closed))
    }

    /// Ticks logged so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Closes the file after a completed run.
    pub fn finish(self) -> Result<RecordStats, RecordError> {
        self.finish_with(RunEnd::Completed)
    }

    /// Writes `run_end` metadata (status, ticks, last t), the summary, indexes and footer.
    pub fn finish_with(mut self, end: RunEnd) -> Result<RecordStats, RecordError> {
        let t_end = self.last_t.unwrap_or(0.0);
        let mut meta = BTreeMap::from([
            ("status".to_string(), end.as_str().to_string()),
            ("ticks".to_string(), self.ticks.to_string()),
            ("t_end".to_string(), format!("{t_end}")),
        ]);
        if let RunEnd::Failed(message) = &end {
            meta.insert("error".to_string(), message.clone());
        }
        self.submit(true)?;
        let mut out = self.sink.take().ok_or(RecordError::Closed)?.into_out()?;
        out.metadata("run_end", meta)?;
        let summary = out
            .writer
            .finish()
            .map_err(|source| out.write_error(source))?;
        let chunks = summary.stats.map_or(0, |s| s.chunk_count);
        let path = out.path.clone();
        let close_error = |source| RecordError::Close {
            path: path.clone(),
            source,
        };
        let mut file = out
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| close_error(e.into_error()))?;
        file.flush().map_err(close_error)?;
        // On disk before it takes the final name: a crash after the rename cannot leave a
        // truncated file under it.
        file.sync_all().map_err(close_error)?;
        let bytes = file.metadata().map_err(close_error)?.len();
        drop(file);
        std::fs::rename(&path, &self.path).map_err(|source| RecordError::Close {
            path: self.path.clone(),
            source,
        })?;
        Ok(RecordStats {
            messages: out.messages,
            ticks: self.ticks,
            bytes,
            chunks,
            t_end,
            skipped_meshes: self.skipped_meshes,
        })
    }
}

impl Writer {
    /// Builds the messages of the tick `d` and writes them (taking the layout it carries).
    fn write_tick(&mut self, d: &mut TickData) -> Result<(), RecordError> {
        if let Some(layout) = d.layout.take() {
            self.layout = *layout;
        }
        self.fill(d, timestamp(d.ns));
        self.out.write_tick(&self.channels, d.ns, &self.msgs)
    }

    /// Every per-tick message at the tick `d`.
    fn fill(&mut self, d: &TickData, stamp: Timestamp) {
        let layout = &self.layout;
        let m = &mut self.msgs;
        fill_tf(&mut m.tf, d, self.root_is_world, &self.branches, stamp);
        let m = bounded_solve(m, d);
        m.joint_states.timestamp = Some(stamp);
        for ((j, &q), &v) in m
            .joint_states
            .joints
            .iter_mut()
            .zip(&d.q)
            .zip(&d.qdot_measured)
        {
            j.position = Some(q);
            j.velocity = Some(v);
        }
        fill_command(&mut m.command, d, stamp);
        fill_tasks(&mut m.tasks, stamp, d, layout);
        fill_distances(&mut m.distances, d, layout, &self.obstacle_names, stamp);
        fill_priority(&mut m.priority, d, layout, stamp);
        // The sphere of the last tick with a desired point stays when this one has none.
        place_desired(&mut m.desired.entities[0], stamp, d, layout);
    }
}

/// `/tf` at the tick `d` in `tf` (the layout of [`tf_layout`]).
fn fill_tf(
    tf: &mut FrameTransforms,
    d: &TickData,
    root_is_world: bool,
    branch_poses: &[Isometry3<f64>],
    stamp: Timestamp,
) {
    let skip = usize::from(root_is_world);
    let transforms = &mut tf.transforms;
    let (links, rest) = transforms.split_at_mut(d.frames.len() - skip);
    let (branches, obstacles) = rest.split_at_mut(branch_poses.len());
    let mut parent_world = Isometry3::identity();
    for (i, world) in d.frames.iter().enumerate() {
        if i >= skip {
            set_transform(&mut links[i - skip], stamp, &(parent_world.inv_mul(world)));
        }
        parent_world = *world;
    }
    for (tf, pose) in branches.iter_mut().zip(branch_poses) {
        set_transform(tf, stamp, pose);
    }
    for (tf, pose) in obstacles.iter_mut().zip(&d.obstacles) {
        set_transform(tf, stamp, pose);
    }
}

/// `/command` of one tick: commanded, solver and applied rates, the velocity scale and the
/// position-limited joints.
fn fill_command(c: &mut JointCommand, d: &TickData, stamp: Timestamp) {
    c.timestamp = Some(stamp);
    c.commanded.clear();
    c.commanded.extend_from_slice(&d.qdot_cmd);
    c.solver.clear();
    c.solver.extend_from_slice(&d.qdot_solver);
    c.applied.clear();
    c.applied.extend_from_slice(&d.qdot_applied);
    c.velocity_scale = d.velocity_scale;
    c.position_limited.clear();
    c.position_limited.extend_from_slice(&d.position_limited);
}

/// `/control/distances` of one tick: each watched point against its nearest obstacle.
fn fill_distances(
    dist: &mut ControlDistances,
    d: &TickData,
    layout: &Layout,
    obstacle_names: &[String],
    stamp: Timestamp,
) {
    dist.timestamp = Some(stamp);
    dist.points
        .resize_with(d.points.len(), ControlPoint::default);
    let mut min_distance: Option<f64> = None;
    for ((dst, src), name) in dist.points.iter_mut().zip(&d.points).zip(&layout.points) {
        if dst.name != *name {
            dst.name.clone_from(name);
        }
        dst.position = Some(src.position.into());
        dst.distance = finite(src.distance);
        if let Some(x) = dst.distance {
            min_distance = Some(min_distance.map_or(x, |m: f64| m.min(x)));
        }
        let nearest = src.nearest.filter(|&i| i < obstacle_names.len());
        let name = nearest.map_or("", |i| obstacle_names[i].as_str());
        set_str(&mut dst.nearest, name);
        dst.nearest_index = nearest.map_or(-1, |i| i as i32);
        let closest = if nearest.is_some() && src.closest.iter().all(|x| x.is_finite()) {
            src.closest
        } else {
            src.position
        };
        dst.closest = Some(closest.into());
        set_str(&mut dst.region, messages::region_name(src.region));
    }
    dist.min_distance = min_distance;
}

/// `/control/priority` of one tick: the stack order, F and each task's state.
fn fill_priority(p: &mut ControlPriority, d: &TickData, layout: &Layout, stamp: Timestamp) {
    p.timestamp = Some(stamp);
    let order_names = || d.order.iter().map(|&i| layout.tasks[i].name.as_str());
    set_strings(&mut p.order, order_names());
    p.order_text.clear();
    for (k, name) in order_names().enumerate() {
        if k > 0 {
            p.order_text.push_str(" > ");
        }
        p.order_text.push_str(name);
    }
    p.order_changed = d.order_changed;
    p.stack.resize_with(d.order.len(), StackEntry::default);
    for (dst, &i) in p.stack.iter_mut().zip(&d.order) {
        let (task, name) = (&d.tasks[i], &layout.tasks[i].name);
        if dst.name != *name {
            dst.name.clone_from(name);
        }
        set_str(&mut dst.state, messages::state_name(task.state));
        dst.dims = task.dims as u32;
    }
    p.f.resize_with(d.f_rows, MatrixRow::default);
    for (r, dst) in p.f.iter_mut().enumerate() {
        dst.values.clear();
        dst.values.extend(d.f_row(r));
    }
    set_strings(
        &mut p.row_tasks,
        d.order
            .iter()
            .flat_map(|&i| std::iter::repeat_n(layout.tasks[i].name.as_str(), d.tasks[i].dims)),
    );
}

/// The run loop's sink: every tick goes to [`Recorder::log_tick`]; closing stays the caller's
/// ([`Recorder::finish_with`], with how the run ended).
impl TickSink for Recorder {
    fn tick(&mut self, frame: &TickFrame) -> Result<(), SinkError> {
        Ok(self.log_tick(frame)?)
    }
}

/// `/control/tasks` from the tick's task records.
fn fill_tasks(tasks: &mut ControlTasks, stamp: Timestamp, d: &TickData, layout: &Layout) {
    tasks.timestamp = Some(stamp);
    tasks.tasks.resize_with(d.tasks.len(), Task::default);
    for ((dst, src), names) in tasks.tasks.iter_mut().zip(&d.tasks).zip(&layout.tasks) {
        if dst.name != names.name {
            dst.name.clone_from(&names.name);
        }
        set_str(&mut dst.kind, names.kind);
        set_str(&mut dst.unit, names.unit);
        dst.signals
            .resize_with(names.signals.len(), Signal::default);
        for (dst, s) in dst.signals.iter_mut().zip(&names.signals) {
            set_str(&mut dst.name, s.name);
            dst.values.clear();
            dst.values.extend_from_slice(s.values(&d.signals));
        }
        dst.dims = src.dims as u32;
        dst.in_stack = src.in_stack;
        dst.rank = src.rank.map_or(-1, |r| r as i32);
        set_str(&mut dst.region, messages::region_name(src.region));
        dst.cost = finite(src.cost);
        dst.error = src.error;
        dst.residual = src.residual;
        set_str(&mut dst.state, messages::state_name(src.state));
    }
}

/// A sphere on `/scene/desired` at every task's desired point (its 3-vector signal `desired`);
/// with none, the first sphere stays where it was.
fn place_desired(desired: &mut SceneEntity, stamp: Timestamp, d: &TickData, layout: &Layout) {
    desired.timestamp = Some(stamp);
    let signal = |t: &tick::TaskLayout| {
        let s = t.signals.iter().find(|s| s.name == "desired")?;
        Some(s.values(&d.signals))
    };
    let points = layout.tasks.iter().filter_map(|t| match signal(t) {
        Some(&[x, y, z]) => Some(Isometry3::translation(x, y, z)),
        _ => None,
    });
    let mut count = 0;
    for p in points {
        if count == desired.spheres.len() {
            let sphere = desired.spheres[0];
            desired.spheres.push(sphere);
        }
        desired.spheres[count].pose = Some(scene::pose(&p));
        count += 1;
    }
    desired.spheres.truncate(count.max(1));
}

/// Without [`Recorder::finish`] (an early return, a panic): wait for the writer thread, then
/// the `mcap` writer finishes the file as it drops.
impl Drop for Recorder {
    fn drop(&mut self) {
        if self.sink.is_some() {
            let _ = self.submit(true);
        }
        if let Some(sink) = self.sink.take() {
            let _ = sink.into_out();
        }
    }
}
