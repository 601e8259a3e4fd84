//! Reading a recorded run back: the command stream of `/command`, the measured joint positions
//! of `/joint_states`, the stack changes of `/control/priority`, the robot and scene the run was
//! made with (`tpm check-limits`).

use crate::messages::{ControlPriority, JointCommand, RobotDescription};
use foxglove::schemas::JointStates;
use prost::Message;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file cannot be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The log.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not MCAP (or is truncated).
    #[error("{path}: not a readable MCAP file: {source}")]
    Mcap {
        /// The log.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message does not decode as its topic's type.
    #[error("{path}: message {index} on {topic} does not decode: {source}")]
    Decode {
        /// The log.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// Its position in the file.
        index: usize,
        /// Why.
        source: prost::DecodeError,
    },
    /// The file is MCAP but not a tpm run log.
    #[error("{path}: {message}")]
    Content {
        /// The log.
        path: PathBuf,
        /// What is missing or inconsistent.
        message: String,
    },
}

/// The command stream of a run, one row per controller tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CommandLog {
    /// Joint names of `/command`.
    pub joint_names: Vec<String>,
    /// Simulation time of each tick, s.
    pub t: Vec<f64>,
    /// `/command` `commanded`: the rates the controller sent, rad/s.
    pub commanded: Vec<Vec<f64>>,
    /// Per tick, the positions of the `/command` joints (matched by name) in the `/joint_states`
    /// of the same tick: where the arm was when the controller commanded (rad, or m). `None`
    /// when some tick has no `/joint_states` with a position for each of them (a log without
    /// the topic, or written by another tool).
    pub measured_q: Option<Vec<Vec<f64>>>,
    /// Per tick: some joint was held back from its position limit.
    pub position_limited: Vec<bool>,
    /// Per tick: the stack order changed (from `/control/priority`; false when absent).
    pub order_changed: Vec<bool>,
    /// Per tick: the bounded solve scaled some task below 1, or the acceleration limits the
    /// change of the command (false when not recorded).
    pub task_scaled: Vec<bool>,
    /// The URDF of `/robot_description`.
    pub urdf: Option<String>,
    /// MCAP metadata `scene` `text`: the scene file of the run.
    pub scene_text: Option<String>,
    /// MCAP metadata `run`.
    pub run: BTreeMap<String, String>,
}

impl CommandLog {
    /// Reads `path` whole (logs are a few MB per simulated minute).
    pub fn read(path: &Path) -> Result<CommandLog, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        CommandLog::from_bytes(path, &bytes)
    }

    /// Reads a log's `bytes`; errors name `path`.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<CommandLog, ReadError> {
        let mcap_error = |source| ReadError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        crate::recover::check_damage(bytes).map_err(mcap_error)?;
        let mut log = CommandLog::default();
        let start_ns = |run: &BTreeMap<String, String>| -> u64 {
            run.get("start_offset_ns")
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        for record in mcap::read::LinearReader::new(bytes).map_err(mcap_error)? {
            if let mcap::records::Record::Metadata(m) = record.map_err(mcap_error)? {
                match m.name.as_str() {
                    "run" => log.run = m.metadata,
                    "scene" => log.scene_text = m.metadata.get("text").cloned(),
                    _ => {}
                }
            }
        }
        let t0 = start_ns(&log.run);
        let mut priority: BTreeMap<u64, bool> = BTreeMap::new();
        let mut commands = 0usize;
        let mut times_ns = Vec::new();
        let mut measured = Measured::default();
        for (index, message) in mcap::MessageStream::new(bytes)
            .map_err(mcap_error)?
            .enumerate()
        {
            let message = message.map_err(mcap_error)?;
            let topic = message.channel.topic.as_str();
            let decode = |source| ReadError::Decode {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                index,
                source,
            };
            match topic {
                "/command" => {
                    let c = JointCommand::decode(&message.data[..]).map_err(decode)?;
                    if commands == 0 {
                        log.joint_names = c.joint_names.clone();
                    } else if c.commanded.len() != log.joint_names.len() {
                        return Err(ReadError::Content {
                            path: path.to_path_buf(),
                            message: format!(
                                "/command message {commands} has {} joints, the first had {}",
                                c.commanded.len(),
                                log.joint_names.len()
                            ),
                        });
                    }
                    commands += 1;
                    measured.tick(message.log_time, &log.joint_names);
                    times_ns.push(message.log_time);
                    log.t
                        .push(message.log_time.saturating_sub(t0) as f64 * 1e-9);
                    log.position_limited
                        .push(c.position_limited.iter().any(|&b| b));
                    log.task_scaled.push(
                        c.min_task_scale.is_some_and(|s| s < 1.0)
                            || c.acceleration_scale.is_some_and(|s| s < 1.0),
                    );
                    log.commanded.push(c.commanded);
                }
                "/control/priority" => {
                    let p = ControlPriority::decode(&message.data[..]).map_err(decode)?;
                    priority.insert(message.log_time, p.order_changed);
                }
                "/joint_states" => {
                    let s = JointStates::decode(&message.data[..]).map_err(decode)?;
                    measured.states(message.log_time, s);
                }
                "/robot_description" => {
                    let r = RobotDescription::decode(&message.data[..]).map_err(decode)?;
                    log.urdf = Some(r.data);
                }
                _ => {}
            }
        }
        if commands == 0 {
            return Err(ReadError::Content {
                path: path.to_path_buf(),
                message: "no /command messages: not a tpm run log".into(),
            });
        }
        log.order_changed = times_ns
            .iter()
            .map(|t| priority.get(t).copied().unwrap_or(false))
            .collect();
        log.measured_q = measured.rows;
        Ok(log)
    }

    /// The control period of the run, s: metadata `dt` times `control_divider`, else the
    /// spacing of the first two ticks.
    pub fn period(&self) -> Option<f64> {
        let meta = |k: &str| self.run.get(k).and_then(|v| v.parse::<f64>().ok());
        match (meta("dt"), meta("control_divider")) {
            (Some(dt), Some(d)) => Some(dt * d),
            (Some(dt), None) => Some(dt),
            _ => self.t.get(1).map(|t1| t1 - self.t[0]),
        }
    }
}

/// The `/joint_states` positions of each `/command` tick, as the messages stream by: the recorder
/// writes a tick's `/joint_states` just before its `/command`, at the same log time.
struct Measured {
    /// The last `/joint_states`, with its log time.
    last: Option<(u64, JointStates)>,
    /// One row a tick so far; `None` once a tick had none.
    rows: Option<Vec<Vec<f64>>>,
}

impl Default for Measured {
    fn default() -> Self {
        Measured {
            last: None,
            rows: Some(Vec::new()),
        }
    }
}

impl Measured {
    /// A `/joint_states` message at `ns`.
    fn states(&mut self, ns: u64, s: JointStates) {
        self.last = Some((ns, s));
    }

    /// A `/command` tick at `ns` of the joints `names`: their positions in the `/joint_states`
    /// of the same time, by name.
    fn tick(&mut self, ns: u64, names: &[String]) {
        let Some(rows) = &mut self.rows else { return };
        let row = match &self.last {
            Some((at, s)) if *at == ns => names
                .iter()
                .map(|name| {
                    s.joints
                        .iter()
                        .find(|j| j.name == *name)
                        .and_then(|j| j.position)
                })
                .collect::<Option<Vec<f64>>>(),
            _ => None,
        };
        match row {
            Some(row) => rows.push(row),
            None => self.rows = None,
        }
    }
}

impl CommandLog {
    /// The largest one-tick change `max_j |u_t - u_{t-1}|` of the command at a tick where the
    /// stack order changed, and its time; `None` without order changes.
    pub fn largest_step_at_reordering(&self) -> Option<(f64, f64)> {
        let mut best: Option<(f64, f64)> = None;
        for i in 1..self.t.len() {
            if !self.order_changed[i] {
                continue;
            }
            let step = self.commanded[i]
                .iter()
                .zip(&self.commanded[i - 1])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if best.is_none_or(|b| step > b.0) {
                best = Some((step, self.t[i]));
            }
        }
        best
    }
}
