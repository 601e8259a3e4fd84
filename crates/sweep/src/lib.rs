//! `tpm sweep`: the controller over many random scenes drawn from a sweep file, each scene run
//! under every setting of a grid (policy x solver x any controller key), on every core, in
//! deterministic shards that `merge` joins into the same files as one unsharded run.
//!
//! Output folder: `scenes/<index>.toml` (every drawn scene, runnable alone with `tpm run`),
//! `results.parquet` (one row per run), `timing.csv` (wall-clock figures, kept apart so the
//! results are byte-identical from one run to the next), `summary.md` and PNG figures,
//! `logs/<index>-<setting>.mcap` (per `--logs`), `manifest.toml` (what `merge` checks).
#![warn(missing_docs)]

pub mod draw;
pub mod figures;
pub mod results;
pub mod spec;
pub mod stats;

pub use draw::{Base, DrawError, Drawn, Redraws};
pub use results::{Row, Timing};
pub use spec::{Spec, SpecError};

use control::TickRecord;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::{Prepared, RunOptions, Scene, TickFrame};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
/// Why a sweep or a merge failed.
pub enum SweepError {
    #[error(transparent)]
    /// The sweep file is invalid or unreadable.
    Spec(#[from] SpecError),
    /// The base scene, or a grid value that makes it invalid: the user's input.
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    /// A scene could not be drawn.
    Draw(#[from] DrawError),
    #[error(transparent)]
    /// Reading or writing `results.parquet` or `timing.csv` failed.
    Results(#[from] results::ResultsError),
    #[error(transparent)]
    /// A figure could not be drawn.
    Figure(#[from] figures::FigureError),
    #[error("{path}: {source}")]
    /// A file or folder could not be read or written.
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// `merge` was given folders that are not the shards of one sweep.
    #[error("{0}")]
    Merge(String),
}

impl SweepError {
    /// The error lies in the user's input (a file, an argument): exit code 2.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            SweepError::Spec(_)
                | SweepError::Input(_)
                | SweepError::Draw(DrawError::Exhausted { .. })
                | SweepError::Merge(_)
        )
    }
}

/// Which runs keep their MCAP log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Logs {
    /// No run keeps its log.
    None,
    /// Runs with a contact or an error (run again with the recorder: runs are deterministic).
    #[default]
    Failures,
    /// Every run keeps its log.
    All,
}

/// Slice `index` of `count`: the scenes whose index is `index` modulo `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard's slice, 0 <= index < count.
    pub index: u64,
    /// Number of shards the scenes are split into (>= 1).
    pub count: u64,
}

impl Shard {
    /// The single shard that holds every scene.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// `I/N` with 0 <= I < N.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (i, n) = text
            .split_once('/')
            .ok_or_else(|| format!("--shard `{text}`: expected I/N (e.g. 0/4) or auto"))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| format!("--shard `{text}`: I is not a whole number"))?;
        let count: u64 = n
            .trim()
            .parse()
            .map_err(|_| format!("--shard `{text}`: N is not a whole number"))?;
        if count == 0 || index >= count {
            return Err(format!("--shard `{text}`: expected 0 <= I < N"));
        }
        Ok(Shard { index, count })
    }

    /// The shard a scheduler gives this task: Slurm's `SLURM_ARRAY_TASK_ID` (minus
    /// `SLURM_ARRAY_TASK_MIN`, default 0) of `SLURM_ARRAY_TASK_COUNT`, or a Kubernetes Indexed
    /// Job's `JOB_COMPLETION_INDEX` of `TPM_SHARD_COUNT` (the job file sets it to its
    /// `completions`).
    /// A stepped array (`--array=0-18:2`) counts in `SLURM_ARRAY_TASK_STEP`; an array that is
    /// not one range (`--array=1,3,8`) is refused in every task, since its IDs give no shard.
    pub fn from_env(var: &dyn Fn(&str) -> Option<String>) -> Result<Shard, String> {
        let number = |name: &str| -> Result<Option<u64>, String> {
            match var(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse()
                    .map(Some)
                    .map_err(|_| format!("--shard auto: {name} = `{v}` is not a whole number")),
            }
        };
        let (index, count, names) = if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let count = number("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                "--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not",
            )?;
            (
                slurm_array_index(id, count, &number)?,
                count,
                "SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT",
            )
        } else if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number("TPM_SHARD_COUNT")?.ok_or(
                "--shard auto: JOB_COMPLETION_INDEX is set but TPM_SHARD_COUNT is not (set it to the job's completions)",
            )?;
            (index, count, "JOB_COMPLETION_INDEX/TPM_SHARD_COUNT")
        } else {
            return Err("--shard auto: neither SLURM_ARRAY_TASK_ID (Slurm array job) nor JOB_COMPLETION_INDEX (Kubernetes Indexed Job) is set".into());
        };
        if count == 0 || index >= count {
            return Err(format!(
                "--shard auto: {names} = {index}/{count}: expected 0 <= I < N"
            ));
        }
        Ok(Shard { index, count })
    }

    /// Whether scene index `scene` belongs to this shard.
    pub fn contains(&self, scene: u64) -> bool {
        scene % self.count == self.index
    }
}

/// Task `id` of a Slurm array of `count` tasks as a shard index: `(id - MIN) / STEP`, when the
/// array's IDs are the range `MIN, MIN + STEP, ..., MAX` with `MAX = MIN + (count - 1) STEP`.
fn slurm_array_index(
    id: u64,
    count: u64,
    number: &dyn Fn(&str) -> Result<Option<u64>, String>,
) -> Result<u64, String> {
    let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
    let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
    let max = number("SLURM_ARRAY_TASK_MAX")?;
    let range = count
        .checked_sub(1)
        .and_then(|n| n.checked_mul(step))
        .and_then(|span| span.checked_add(min));
    if let Some(max) = max.filter(|&max| count > 0 && range != Some(max)) {
        return Err(format!(
            "--shard auto: the array's task IDs are not one range MIN-MAX[:STEP] \
             (SLURM_ARRAY_TASK_MIN = {min}, SLURM_ARRAY_TASK_MAX = {max}, \
             SLURM_ARRAY_TASK_STEP = {step}, SLURM_ARRAY_TASK_COUNT = {count}): \
             submit with --array=0-{}",
            count - 1
        ));
    }
    let offset = id
        .checked_sub(min)
        .ok_or("--shard auto: SLURM_ARRAY_TASK_ID < SLURM_ARRAY_TASK_MIN")?;
    if offset % step != 0 {
        return Err(format!(
            "--shard auto: SLURM_ARRAY_TASK_ID = {id} is not SLURM_ARRAY_TASK_MIN = {min} plus a \
             multiple of SLURM_ARRAY_TASK_STEP = {step}"
        ));
    }
    Ok(offset / step)
}

/// What `tpm sweep` was asked for.
#[derive(Clone, Debug)]
pub struct SweepOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Overrides the sweep file's number of scenes.
    pub count: Option<u64>,
    /// Worker threads (>= 1).
    pub jobs: usize,
    /// Slice of the scenes this process runs.
    pub shard: Shard,
    /// Which runs keep their MCAP log.
    pub logs: Logs,
}

/// What the sweep tells its caller as it goes.
#[derive(Clone, Copy, Debug)]
pub enum Progress {
    /// Drawing the shard's scenes.
    Drawing {
        /// Number of scenes to draw.
        scenes: usize,
    },
    /// `done` of `total` runs finished.
    Runs {
        /// Runs finished so far.
        done: usize,
        /// Runs planned.
        total: usize,
    },
}

/// `manifest.toml`: the sweep file's text and which slice this folder holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Full text of the sweep file.
    pub sweep_file: String,
    /// Number of scenes in the whole sweep (all shards).
    pub scenes: u64,
    /// Slice of the scenes this folder holds.
    pub shard: Shard,
    /// Labels of the grid's settings, in grid order.
    pub settings: Vec<String>,
    /// Runs this shard was to do (its scenes times the settings).
    pub runs_planned: u64,
    /// Runs that finished and have a row.
    pub runs_finished: u64,
    /// The sweep was stopped before every planned run finished.
    pub interrupted: bool,
}

/// What a finished (or interrupted) sweep wrote.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Runs this shard was to do.
    pub runs_planned: usize,
    /// One row per finished run, sorted by scene index then setting.
    pub rows: Vec<Row>,
    /// Wall-clock figures of the finished runs.
    pub timings: Vec<Timing>,
    /// The sweep was stopped before every planned run finished.
    pub interrupted: bool,
    /// Wall-clock time of the whole sweep, s.
    pub wall_seconds: f64,
    /// The `summary.md` file written.
    pub summary: PathBuf,
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Per-tick figures the run summary does not keep.
struct TickStats {
    critical: f64,
    dangerous: f64,
    tick: f64,
    min_distance: f64,
    below_critical: u64,
    below_dangerous: u64,
    previous: Vec<f64>,
    peak_acceleration: f64,
    min_scale: f64,
}

impl TickStats {
    fn add(&mut self, record: &TickRecord) {
        let d = record
            .points
            .iter()
            .filter(|p| p.nearest.is_some())
            .map(|p| p.distance)
            .fold(f64::INFINITY, f64::min);
        if d.is_finite() {
            self.min_distance = self.min_distance.min(d);
        }
        self.below_critical += u64::from(d < self.critical);
        self.below_dangerous += u64::from(d < self.dangerous);
        for (prev, v) in self.previous.iter_mut().zip(record.qdot_cmd.iter()) {
            self.peak_acceleration = self.peak_acceleration.max((v - *prev).abs() / self.tick);
            *prev = *v;
        }
        self.min_scale = self.min_scale.min(record.velocity_scale);
    }
}

/// The row of a run that produced no figures (yet): the scene's columns, NaN elsewhere.
fn blank_row(drawn: &Drawn, setting_index: usize, label: &str) -> Row {
    Row {
        index: drawn.index as i64,
        setting_index: setting_index as i64,
        setting: label.to_string(),
        policy: String::new(),
        solver: String::new(),
        path: drawn.path.name().into(),
        obstacles: drawn.obstacles as i64,
        moving_obstacles: drawn.moving as i64,
        redraws_intersecting: i64::from(drawn.redraws.intersecting),
        redraws_unreachable: i64::from(drawn.redraws.unreachable),
        status: "ok".into(),
        collision_free: false,
        contacts: 0,
        min_distance: f64::NAN,
        min_distance_ee: f64::NAN,
        time_below_critical: f64::NAN,
        time_below_dangerous: f64::NAN,
        ee_error_max: f64::NAN,
        ee_error_rms: f64::NAN,
        ee_error_final: f64::NAN,
        elevation_error_max: f64::NAN,
        elevation_error_rms: f64::NAN,
        elevation_error_final: f64::NAN,
        reorderings: 0,
        peak_joint_rate: f64::NAN,
        peak_joint_rate_ratio: f64::NAN,
        peak_joint_acceleration: f64::NAN,
        min_velocity_scale: f64::NAN,
        velocity_limited_ticks: 0,
        position_limited_ticks: 0,
        physics_lag_max: f64::NAN,
        ticks: 0,
        simulated_time: 0.0,
    }
}

/// The figures of a finished run.
fn fill_row(row: &mut Row, s: &sim::Summary, t: &TickStats) {
    row.policy = s.policy.clone();
    row.solver = s.solver.clone();
    row.collision_free = s.contacts == 0;
    row.contacts = s.contacts as i64;
    row.min_distance = if t.min_distance.is_finite() {
        t.min_distance
    } else {
        f64::NAN
    };
    row.min_distance_ee = s
        .points
        .first()
        .and_then(|p| p.min_distance)
        .unwrap_or(f64::NAN);
    row.time_below_critical = t.below_critical as f64 * t.tick;
    row.time_below_dangerous = t.below_dangerous as f64 * t.tick;
    let ee = s.task_error("end_effector");
    let elevation = s.task_error("elevation");
    row.ee_error_max = ee.max;
    row.ee_error_rms = ee.rms;
    row.ee_error_final = ee.last;
    row.elevation_error_max = elevation.max;
    row.elevation_error_rms = elevation.rms;
    row.elevation_error_final = elevation.last;
    row.reorderings = s.reorderings as i64;
    row.peak_joint_rate = s.joint_rates.iter().map(|r| r.peak).fold(0.0, f64::max);
    row.peak_joint_rate_ratio = s
        .joint_rates
        .iter()
        .map(|r| r.peak / r.limit)
        .fold(0.0, f64::max);
    row.peak_joint_acceleration = t.peak_acceleration;
    row.min_velocity_scale = t.min_scale;
    row.velocity_limited_ticks = s.velocity_limited_ticks as i64;
    row.position_limited_ticks = s.position_limited_ticks as i64;
    row.physics_lag_max = s.physics_lag.as_ref().map_or(f64::NAN, |l| l.max);
    row.ticks = s.ticks as i64;
    row.simulated_time = s.simulated_time;
}

/// One run of scene `drawn` under `setting` on the base scene's physics arm `model`; `None` when
/// it was interrupted.
fn run_one(
    spec: &Spec,
    drawn: &Drawn,
    setting_index: usize,
    options: &SweepOptions,
    stop: &AtomicBool,
    model: &sim::ArmModel,
) -> Option<(Row, Timing)> {
    let started = Instant::now();
    let setting = &spec.settings[setting_index];
    let scene_path = options
        .out
        .join("scenes")
        .join(format!("{}.toml", drawn.index));
    let log = options
        .out
        .join("logs")
        .join(format!("{}-{}.mcap", drawn.index, setting.label));
    let text = drawn.text_for(setting);
    let attempt = |record: bool| -> Result<(sim::Summary, TickStats), String> {
        let scene = Scene::parse(&scene_path, &text).map_err(|e| e.to_string())?;
        let mut prepared = Prepared::with_model(
            scene,
            &RunOptions {
                output: Some(log.clone()),
                record,
                ..RunOptions::default()
            },
            model,
        )
        .map_err(|e| e.to_string())?;
        let c = prepared.controller.config();
        let tick = prepared.scene.dt * f64::from(prepared.scene.control_divider);
        let mut ticks = TickStats {
            critical: c.critical,
            dangerous: c.dangerous,
            tick,
            min_distance: f64::INFINITY,
            below_critical: 0,
            below_dangerous: 0,
            previous: vec![0.0; prepared.controller.chain().dof()],
            peak_acceleration: 0.0,
            min_scale: 1.0,
        };
        let summary =
            report::run_logged(&mut prepared, stop, &mut |_, _| {}, &mut |f: &TickFrame| {
                ticks.add(f.record)
            })
            .map_err(|e| e.to_string())?;
        Ok((summary, ticks))
    };
    let result = attempt(options.logs == Logs::All);
    let failed = match &result {
        Ok((s, _)) => s.contacts > 0,
        Err(_) => true,
    };
    if options.logs == Logs::Failures && failed && !stop.load(Ordering::Relaxed) {
        // Deterministic: the recorded rerun is the same run.
        let _ = attempt(true);
    }
    let mut row = blank_row(drawn, setting_index, &setting.label);
    let mut step_us = 0.0;
    match result {
        Err(message) => row.status = message,
        Ok((s, _)) if s.interrupted => return None,
        Ok((s, t)) => {
            fill_row(&mut row, &s, &t);
            step_us = s.controller_time_median_us;
        }
    }
    let timing = Timing {
        index: row.index,
        setting: row.setting.clone(),
        wall_time: started.elapsed().as_secs_f64(),
        controller_step_median_us: step_us,
    };
    Some((row, timing))
}

/// Checks every grid value, then every setting, against the base scene before anything runs,
/// so a bad value is reported at its key's line in the sweep file.
fn check_settings(spec: &Spec, base_text: &str) -> Result<(), SweepError> {
    let table: toml::Table = base_text
        .parse()
        .map_err(|e: toml::de::Error| SweepError::Input(format!("{}: {e}", spec.base.display())))?;
    let check = |setting: &spec::Setting, what: &str| -> Result<(), SweepError> {
        let mut t = table.clone();
        draw::apply(&mut t, setting);
        let text = toml::to_string(&t).unwrap_or_default();
        Scene::parse(&spec.base, &text)
            .map(|_| ())
            .map_err(|e| match e {
                sim::SceneError::Invalid { message, .. } => message,
                e => e.to_string(),
            })
            .map_err(|m| spec.error_at(&setting.span, format!("{what}: {m}")).into())
    };
    for key in &spec.grid {
        for value in &key.values {
            let one = spec::Setting {
                label: String::new(),
                keys: vec![(key.key.clone(), value.clone())],
                span: key.span.clone(),
            };
            check(&one, &format!("{} = {value}", key.key))?;
        }
    }
    for setting in &spec.settings {
        check(setting, &format!("setting `{}`", setting.label))?;
    }
    Ok(())
}

/// Runs the sweep (or its shard): draws the scenes, writes them, runs every scene under every
/// setting on `options.jobs` threads, writes the results. When `stop` is set, the runs under way
/// end, the finished ones are written and `interrupted` is true.
pub fn run(
    spec: &Spec,
    options: &SweepOptions,
    stop: &AtomicBool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Outcome, SweepError> {
    let started = Instant::now();
    if options.jobs == 0 {
        return Err(SweepError::Input("--jobs must be at least 1".into()));
    }
    let base_text = std::fs::read_to_string(&spec.base).map_err(|e| {
        spec.error_at(
            &spec.base_span,
            format!("base scene {}: {e}", spec.base.display()),
        )
    })?;
    let base = Base::load(spec).map_err(SweepError::Input)?;
    check_settings(spec, &base_text)?;
    let scenes = options.count.unwrap_or(spec.scenes);
    let indices: Vec<u64> = (0..scenes).filter(|i| options.shard.contains(*i)).collect();
    for dir in ["scenes", "logs"] {
        let d = options.out.join(dir);
        std::fs::create_dir_all(&d).map_err(io_error(&d))?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs)
        .build()
        .map_err(|e| SweepError::Input(format!("--jobs {}: {e}", options.jobs)))?;

    progress(Progress::Drawing {
        scenes: indices.len(),
    });
    let drawn: Vec<Drawn> = pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                let d = draw::draw(&base, spec, i)?;
                let path = options.out.join("scenes").join(format!("{i}.toml"));
                std::fs::write(&path, d.file_text(spec, &path)).map_err(io_error(&path))?;
                Ok(d)
            })
            .collect::<Result<Vec<Drawn>, SweepError>>()
    })?;

    let plan: Vec<(usize, usize)> = (0..drawn.len())
        .flat_map(|d| (0..spec.settings.len()).map(move |s| (d, s)))
        .collect();
    let total = plan.len();
    let done = AtomicUsize::new(0);
    progress(Progress::Runs { done: 0, total });
    let finished: Vec<Option<(Row, Timing)>> = pool.install(|| {
        plan.par_iter()
            .map(|&(d, s)| {
                if stop.load(Ordering::Relaxed) {
                    return None;
                }
                let r = run_one(spec, &drawn[d], s, options, stop, base.model());
                if r.is_some() {
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(Progress::Runs { done: n, total });
                }
                r
            })
            .collect()
    });
    let interrupted = finished.iter().any(Option::is_none);
    let (rows, timings): (Vec<Row>, Vec<Timing>) = finished.into_iter().flatten().unzip();
    let manifest = Manifest {
        sweep_file: spec.text.clone(),
        scenes,
        shard: options.shard,
        settings: spec.settings.iter().map(|s| s.label.clone()).collect(),
        runs_planned: total as u64,
        runs_finished: rows.len() as u64,
        interrupted,
    };
    let summary = write_outputs(&options.out, spec, &manifest, &rows, &timings)?;
    Ok(Outcome {
        runs_planned: total,
        rows,
        timings,
        interrupted,
        wall_seconds: started.elapsed().as_secs_f64(),
        summary,
    })
}

/// results.parquet, timing.csv, manifest.toml, summary.md and the figures.
fn write_outputs(
    out: &Path,
    spec: &Spec,
    manifest: &Manifest,
    rows: &[Row],
    timings: &[Timing],
) -> Result<PathBuf, SweepError> {
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    results::write_parquet(&out.join("results.parquet"), rows)?;
    results::write_timing(&out.join("timing.csv"), timings)?;
    let text = toml::to_string(manifest).unwrap_or_default();
    results::write_file(&out.join("manifest.toml"), text.as_bytes())?;
    let figures = figures::draw_all(out, &manifest.settings, rows)?;
    let md = stats::summary_markdown(spec, manifest, rows, &figures);
    let path = out.join("summary.md");
    results::write_file(&path, md.as_bytes())?;
    Ok(path)
}

fn read_manifest(dir: &Path) -> Result<Manifest, SweepError> {
    let path = dir.join("manifest.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        SweepError::Merge(format!(
            "{}: {e} (not the output folder of a tpm sweep?)",
            path.display()
        ))
    })?;
    toml::from_str(&text).map_err(|e| SweepError::Merge(format!("{}: {e}", path.display())))
}

/// Joins the output folders of the shards of one sweep into `out`: the same results.parquet
/// and summary.md as one unsharded run, plus the shards' scene files and logs.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Outcome, SweepError> {
    let started = Instant::now();
    if dirs.is_empty() {
        return Err(SweepError::Merge("merge needs at least one folder".into()));
    }
    let manifests: Vec<Manifest> = dirs
        .iter()
        .map(|d| read_manifest(d))
        .collect::<Result<_, _>>()?;
    let first = &manifests[0];
    let count = first.shard.count;
    let mut seen = vec![None::<&Path>; count as usize];
    for (m, dir) in manifests.iter().zip(dirs) {
        if m.sweep_file != first.sweep_file || m.scenes != first.scenes {
            return Err(SweepError::Merge(format!(
                "{} and {} are not shards of the same sweep (sweep file or --count differ)",
                dirs[0].display(),
                dir.display()
            )));
        }
        if m.shard.count != count {
            return Err(SweepError::Merge(format!(
                "{} is shard {}/{}, {} is shard {}/{}: not one split",
                dirs[0].display(),
                first.shard.index,
                count,
                dir.display(),
                m.shard.index,
                m.shard.count
            )));
        }
        if let Some(other) = seen[m.shard.index as usize].replace(dir) {
            return Err(SweepError::Merge(format!(
                "{} and {} both hold shard {}/{count}",
                other.display(),
                dir.display(),
                m.shard.index
            )));
        }
        if m.interrupted || m.runs_finished != m.runs_planned {
            return Err(SweepError::Merge(format!(
                "{} holds {} of its {} runs (interrupted): run that shard again",
                dir.display(),
                m.runs_finished,
                m.runs_planned
            )));
        }
    }
    if let Some(missing) = seen.iter().position(Option::is_none) {
        return Err(SweepError::Merge(format!(
            "shard {missing}/{count} is missing"
        )));
    }
    let spec = Spec::parse(Path::new("manifest.toml"), &first.sweep_file)?;
    let mut rows = Vec::new();
    let mut timings = Vec::new();
    for dir in dirs {
        rows.extend(results::read_parquet(&dir.join("results.parquet"))?);
        timings.extend(results::read_timing(&dir.join("timing.csv"))?);
        copy_scenes(&dir.join("scenes"), &out.join("scenes"))?;
        copy_dir(&dir.join("logs"), &out.join("logs"))?;
    }
    rows.sort_by_key(|r| (r.index, r.setting_index));
    let order: std::collections::HashMap<(i64, &str), (i64, i64)> = rows
        .iter()
        .map(|r| ((r.index, r.setting.as_str()), (r.index, r.setting_index)))
        .collect();
    timings.sort_by_key(|t| order.get(&(t.index, t.setting.as_str())).copied());
    let manifest = Manifest {
        shard: Shard::WHOLE,
        runs_planned: manifests.iter().map(|m| m.runs_planned).sum(),
        runs_finished: rows.len() as u64,
        interrupted: false,
        ..first.clone()
    };
    let summary = write_outputs(out, &spec, &manifest, &rows, &timings)?;
    Ok(Outcome {
        runs_planned: manifest.runs_planned as usize,
        rows,
        timings,
        interrupted: false,
        wall_seconds: started.elapsed().as_secs_f64(),
        summary,
    })
}

/// A shard's scene files, copied with their rerun commands naming the copy instead of the
/// shard's file, so the merged folder stands alone.
fn copy_scenes(from: &Path, to: &Path) -> Result<(), SweepError> {
    let Ok(entries) = std::fs::read_dir(from) else {
        return Ok(());
    };
    std::fs::create_dir_all(to).map_err(io_error(to))?;
    for entry in entries {
        let entry = entry.map_err(io_error(from))?;
        let text = std::fs::read_to_string(entry.path()).map_err(io_error(&entry.path()))?;
        let target = to.join(entry.file_name());
        let name = Path::new("scenes").join(entry.file_name());
        let text = rehome_rerun_commands(&text, &name.display().to_string(), &target);
        std::fs::write(&target, text).map_err(io_error(&target))?;
    }
    Ok(())
}

/// In the header lines `#   <setting>: tpm run <path> <flags>`, the `<path>` that ends in
/// `tail` (`scenes/<index>.toml`) becomes `target`; every other byte is kept.
fn rehome_rerun_commands(text: &str, tail: &str, target: &Path) -> String {
    text.split_inclusive('\n')
        .map(|line| {
            let Some((head, rest)) = line
                .split_once(": tpm run ")
                .filter(|_| line.starts_with('#'))
            else {
                return line.to_string();
            };
            match rest.find(tail) {
                Some(at) => format!(
                    "{head}: tpm run {}{}",
                    target.display(),
                    &rest[at + tail.len()..]
                ),
                None => line.to_string(),
            }
        })
        .collect()
}

fn copy_dir(from: &Path, to: &Path) -> Result<(), SweepError> {
    let Ok(entries) = std::fs::read_dir(from) else {
        return Ok(());
    };
    std::fs::create_dir_all(to).map_err(io_error(to))?;
    for entry in entries {
        let entry = entry.map_err(io_error(from))?;
        let target = to.join(entry.file_name());
        std::fs::copy(entry.path(), &target).map_err(io_error(&target))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| {
            vars.iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shard_auto_reads_slurm_then_kubernetes() {
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_COUNT", "10"),
        ];
        assert_eq!(
            Shard::from_env(&env(&slurm)),
            Ok(Shard {
                index: 7,
                count: 10
            })
        );
        // --array=1-10: the first task is shard 0.
        let offset = [
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "10"),
        ];
        assert_eq!(
            Shard::from_env(&env(&offset)),
            Ok(Shard {
                index: 0,
                count: 10
            })
        );
        // --array=0-4:2, as Slurm 22.05 sets it for task 4: the third task, shard 2.
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert_eq!(
            Shard::from_env(&env(&stepped)),
            Ok(Shard { index: 2, count: 3 })
        );
        // --array=1,3,8 (Slurm: MIN 1, MAX 8, STEP 1, COUNT 3): refused even in task 3, whose
        // ID alone would look like shard 2.
        let list = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        let err = Shard::from_env(&env(&list)).unwrap_err();
        assert!(err.contains("not one range"), "{err}");
        let k8s = [("JOB_COMPLETION_INDEX", "2"), ("TPM_SHARD_COUNT", "4")];
        assert_eq!(
            Shard::from_env(&env(&k8s)),
            Ok(Shard { index: 2, count: 4 })
        );
        assert!(Shard::from_env(&env(&[("JOB_COMPLETION_INDEX", "2")])).is_err());
        assert!(Shard::from_env(&env(&[("SLURM_ARRAY_TASK_ID", "x")])).is_err());
        assert!(Shard::from_env(&env(&[])).is_err());
    }

    #[test]
    fn shards_split_the_indices_once() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { index: 1, count: 3 }));
        assert!(Shard::parse("3/3").is_err() && Shard::parse("1").is_err());
        let shards: Vec<Shard> = (0..3).map(|index| Shard { index, count: 3 }).collect();
        for scene in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.contains(scene)).count(), 1);
        }
    }
}
