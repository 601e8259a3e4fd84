#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod figures;
mod log;
mod results;
mod trace;

pub use figures::{
    FIGURE_HEIGHT, FIGURE_WIDTH, FigureError, FontChoice, PALETTE, figure_files, font_choice,
    font_loaded, write_png,
};
pub use log::{open_log, run_logged};
pub use results::{
    Finding, SolverComparison, TOLERANCE_CLOSED_LOOP, TOLERANCE_SAME_STATE, cluttered_finding,
    far_finding, findings, near_finding, on_path_finding, results_markdown, solver_comparison,
};
pub use trace::{ILL_CONDITIONED_RATE, Shadow, ShadowStats, Trace, max_command_difference};

use control::Policy;
use priority::SolverKind;
use sim::{PhysicsMode, Prepared, RunOptions, Scene, SimError, Summary};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// The scenes run under both policies (§4.1–§4.3).
pub const POLICY_SCENES: [&str; 3] = ["far", "near", "on-path"];
/// The cluttered scenes (§4.4), run with their file's policy.
pub const CLUTTERED_SCENES: [&str; 2] = ["cluttered-2", "cluttered-3"];

/// What `tpm report` was asked for.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// Where the logs, figures and `results.md` go.
    pub out: PathBuf,
    /// The folder holding `far.toml`, `near.toml`, ...
    pub scenes: PathBuf,
    /// Simulated time of every run, s [default: each scene's].
    pub duration: Option<f64>,
    /// [default: each scene's].
    pub physics: Option<PhysicsMode>,
    /// Runs at once (>= 1).
    pub jobs: usize,
    /// How every run carries out a reordering of its stack ([`RunOptions::transition`]):
    /// `Some(0.0)` switches at once, as the report does (`tpm report`'s default), `Some(t)`
    /// blends over t seconds, `None` takes each scene's `transition`.
    pub transition: Option<f64>,
}

/// One run of the report: a scene file, a policy (`None`: the file's) and a solver.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunSpec {
    /// Scene name (`far`, `near`, ...).
    pub scene: String,
    /// The policy; `None` keeps the scene's.
    pub policy: Option<Policy>,
    /// The solver.
    pub solver: SolverKind,
}

/// The report's runs: far, near and on-path under both policies, the cluttered scenes under
/// their own, each with the TPM first and then Siciliano–Slotine.
pub fn plan() -> Vec<RunSpec> {
    let mut runs = Vec::new();
    for solver in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
        for scene in POLICY_SCENES {
            for policy in [Policy::Always, Policy::OnDanger] {
                runs.push(RunSpec {
                    scene: scene.into(),
                    policy: Some(policy),
                    solver,
                });
            }
        }
        for scene in CLUTTERED_SCENES {
            runs.push(RunSpec {
                scene: scene.into(),
                policy: None,
                solver,
            });
        }
    }
    runs
}

/// `scene-policy-solver`, the run's name and the stem of its log.
pub fn run_label(scene: &str, policy: Policy, solver: SolverKind) -> String {
    format!("{scene}-{}-{}", policy.as_str(), solver.as_str())
}

/// One finished run.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// `<scene>-<policy>-<solver>`.
    pub label: String,
    /// The scene file's stem (`far`, `cluttered-2`, ...).
    pub scene: String,
    /// Insertion policy.
    pub policy: Policy,
    /// Solver.
    pub solver: SolverKind,
    /// The run's summary.
    pub summary: Summary,
    /// Every tick, for the figures.
    pub trace: Trace,
    /// Its MCAP log.
    pub log: PathBuf,
    /// D and d of the run's controller, m.
    pub critical: f64,
    /// d (m).
    pub dangerous: f64,
    /// Number of obstacles.
    pub obstacles: usize,
    /// Controller period, s.
    pub tick: f64,
    /// The blend time of a reordering, s (0: an instant switch, the report's).
    pub transition: f64,
    /// TPM runs: the same-state comparison with Siciliano–Slotine.
    pub shadow: Option<ShadowStats>,
}

impl RunResult {
    /// Time during which the smallest distance over all points was below d, s.
    pub fn time_below_dangerous(&self) -> f64 {
        self.trace
            .min_distance()
            .iter()
            .filter(|d| **d < self.dangerous)
            .count() as f64
            * self.tick
    }
}

/// What can stop the report.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// A scene that cannot be loaded or prepared: the user's input.
    #[error("{source}")]
    Scene {
        /// Scene name.
        scene: String,
        /// Why it could not be loaded.
        #[source]
        source: SimError,
    },
    /// `--jobs 0`.
    #[error("--jobs must be at least 1, got {jobs}")]
    Jobs {
        /// The value given.
        jobs: usize,
    },
    /// A run failed.
    #[error("run {label}: {source}")]
    Run {
        /// The run.
        label: String,
        /// Why.
        #[source]
        source: SimError,
    },
    /// The same-state comparison of the solvers failed.
    #[error("run {label}: the same-state solver check: {source}")]
    Shadow {
        /// The run.
        label: String,
        /// Why.
        #[source]
        source: control::ControlError,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Figure(#[from] FigureError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Stopped by Ctrl-C.
    #[error("interrupted")]
    Interrupted,
}

impl ReportError {
    /// The error lies in the user's input (a scene file, an argument).
    pub fn is_input(&self) -> bool {
        matches!(self, ReportError::Scene { .. } | ReportError::Jobs { .. })
    }
}

/// What the runs tell their caller as they go.
#[derive(Clone, Copy, Debug)]
pub enum Progress<'a> {
    /// A run started.
    Started {
        /// The run.
        label: &'a str,
        /// Its index in the plan.
        index: usize,
        /// Runs in the plan.
        total: usize,
    },
    /// About a hundred times per run.
    Running {
        /// The run.
        label: &'a str,
        /// Its index in the plan.
        index: usize,
        /// Simulated time so far (s).
        t: f64,
        /// The run's duration (s).
        duration: f64,
    },
    /// A run finished.
    Finished {
        /// The run.
        label: &'a str,
        /// Its index in the plan.
        index: usize,
        /// Runs in the plan.
        total: usize,
        /// Its wall time (s).
        wall_seconds: f64,
    },
}

/// Loads and checks every scene of `specs` (errors before any run), then runs them on
/// `options.jobs` threads; results come back in `specs` order.
pub fn run_all(
    options: &ReportOptions,
    specs: &[RunSpec],
    stop: &AtomicBool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Vec<RunResult>, ReportError> {
    if options.jobs == 0 {
        return Err(ReportError::Jobs { jobs: 0 });
    }
    std::fs::create_dir_all(&options.out).map_err(|source| ReportError::Io {
        path: options.out.clone(),
        source,
    })?;
    let mut prepared = Vec::with_capacity(specs.len());
    let mut models: Vec<(String, sim::ArmModel)> = Vec::new();
    for spec in specs {
        let path = options.scenes.join(format!("{}.toml", spec.scene));
        let scene = Scene::load(&path).map_err(|e| ReportError::Scene {
            scene: spec.scene.clone(),
            source: e.into(),
        })?;
        let policy = spec.policy.unwrap_or(scene.controller.policy);
        let label = run_label(&spec.scene, policy, spec.solver);
        let run_options = RunOptions {
            policy: Some(policy),
            solver: Some(spec.solver),
            physics: options.physics,
            output: Some(options.out.join(format!("{label}.mcap"))),
            duration: options.duration,
            record: true,
            transition: options.transition,
        };
        // A scene's runs share its physics arm (a mesh arm's collision shapes take most of
        // its start-up).
        let built = models.iter().find(|(name, _)| *name == spec.scene);
        let p = match built {
            Some((_, model)) => Prepared::with_model(scene, &run_options, model),
            None => Prepared::new(scene, &run_options),
        }
        .map_err(|source| ReportError::Scene {
            scene: spec.scene.clone(),
            source,
        })?;
        if built.is_none() {
            models.push((spec.scene.clone(), p.model.clone()));
        }
        prepared.push((spec.clone(), label, Mutex::new(Some(p))));
    }

    let total = prepared.len();
    let next = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<Result<RunResult, ReportError>>>> =
        (0..total).map(|_| Mutex::new(None)).collect();
    let failed = AtomicBool::new(false);
    std::thread::scope(|scope| {
        for _ in 0..options.jobs.min(total) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= total || failed.load(Ordering::Relaxed) {
                        break;
                    }
                    let (spec, label, cell) = &prepared[i];
                    let Some(p) = cell.lock().ok().and_then(|mut c| c.take()) else {
                        continue;
                    };
                    progress(Progress::Started {
                        label,
                        index: i,
                        total,
                    });
                    let started = Instant::now();
                    let result = run_one(spec, label, p, stop, &|t, duration| {
                        progress(Progress::Running {
                            label,
                            index: i,
                            t,
                            duration,
                        })
                    });
                    if result.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    } else {
                        progress(Progress::Finished {
                            label,
                            index: i,
                            total,
                            wall_seconds: started.elapsed().as_secs_f64(),
                        });
                    }
                    if let Ok(mut slot) = results[i].lock() {
                        *slot = Some(result);
                    }
                }
            });
        }
    });
    if stop.load(Ordering::Relaxed) {
        return Err(ReportError::Interrupted);
    }
    let mut out = Vec::with_capacity(total);
    for slot in results {
        match slot.into_inner().ok().flatten() {
            Some(r) => out.push(r?),
            None => return Err(ReportError::Interrupted),
        }
    }
    Ok(out)
}

fn run_one(
    spec: &RunSpec,
    label: &str,
    mut prepared: Prepared,
    stop: &AtomicBool,
    progress: &dyn Fn(f64, f64),
) -> Result<RunResult, ReportError> {
    let joint_names: Vec<String> = prepared
        .controller
        .chain()
        .joints()
        .iter()
        .map(|j| j.name.clone())
        .collect();
    let tick = prepared.scene.dt * f64::from(prepared.scene.control_divider);
    let ticks = (prepared.duration / tick).ceil() as usize + 1;
    let mut shadow = if spec.solver == SolverKind::Tpm {
        Some(
            Shadow::new(&prepared.controller, &prepared.scene.obstacles).map_err(|source| {
                ReportError::Shadow {
                    label: label.into(),
                    source,
                }
            })?,
        )
    } else {
        None
    };
    let mut trace = Trace::with_capacity(ticks);
    let mut shadow_error = None;
    let summary = run_logged(
        &mut prepared,
        stop,
        &mut |t, d| progress(t, d),
        &mut |frame| {
            trace.push(frame, &joint_names);
            if let Some(s) = shadow.as_mut()
                && shadow_error.is_none()
                && let Err(e) = s.step(frame)
            {
                shadow_error = Some(e);
            }
        },
    )
    .map_err(|source| ReportError::Run {
        label: label.into(),
        source,
    })?;
    if let Some(source) = shadow_error {
        return Err(ReportError::Shadow {
            label: label.into(),
            source,
        });
    }
    if summary.interrupted {
        return Err(ReportError::Interrupted);
    }
    let c = prepared.controller.config();
    Ok(RunResult {
        label: label.into(),
        scene: spec.scene.clone(),
        policy: c.policy,
        solver: c.solver,
        critical: c.critical,
        dangerous: c.dangerous,
        obstacles: prepared.scene.obstacles.len(),
        tick,
        transition: c.transition,
        summary,
        trace,
        log: prepared.output.clone(),
        shadow: shadow.map(|s| s.stats),
    })
}

/// The files `write` produced.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    /// `results.md`.
    pub results: PathBuf,
    /// Every PNG figure.
    pub figures: Vec<PathBuf>,
    /// The §4 findings, measured.
    pub findings: Vec<Finding>,
    /// TPM against Siciliano–Slotine.
    pub comparison: SolverComparison,
}

/// Draws the figures of the TPM runs and writes `results.md` into `out`.
pub fn write(out: &Path, runs: &[RunResult]) -> Result<ReportFiles, ReportError> {
    let figures = figures::draw_all(out, runs)?;
    let comparison = solver_comparison(runs);
    let found = findings(runs);
    let text = results_markdown(runs, &comparison, &found, &figures, out);
    let results = out.join("results.md");
    std::fs::write(&results, text).map_err(|source| ReportError::Io {
        path: results.clone(),
        source,
    })?;
    Ok(ReportFiles {
        results,
        figures,
        findings: found,
        comparison,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_runs_every_scene_with_both_solvers() {
        let runs = plan();
        assert_eq!(runs.len(), 2 * (3 * 2 + 2));
        for solver in [SolverKind::Tpm, SolverKind::SicilianoSlotine] {
            for scene in POLICY_SCENES {
                for policy in [Policy::Always, Policy::OnDanger] {
                    assert!(runs.contains(&RunSpec {
                        scene: scene.into(),
                        policy: Some(policy),
                        solver
                    }));
                }
            }
            for scene in CLUTTERED_SCENES {
                assert!(runs.contains(&RunSpec {
                    scene: scene.into(),
                    policy: None,
                    solver
                }));
            }
        }
    }

    #[test]
    fn run_labels_name_scene_policy_and_solver() {
        assert_eq!(
            run_label("near", Policy::Always, SolverKind::Tpm),
            "near-always-tpm"
        );
        assert_eq!(
            run_label("on-path", Policy::OnDanger, SolverKind::SicilianoSlotine),
            "on-path-on-danger-ss"
        );
    }
}
