//! `results.md`: the tables, the TPM/Siciliano–Slotine agreement and the findings of §4.

use super::{CLUTTERED_SCENES, POLICY_SCENES, RunResult, max_command_difference};
use control::Policy;
use priority::SolverKind;
use sim::Summary;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Largest joint-command difference (rad/s) accepted as agreement between the TPM run of a
/// scene and its Siciliano–Slotine run, tick by tick in closed loop: a thousandth of the
/// arm's typical 1 rad/s, below what the figures can show. Also applied to the same-state
/// comparison with the scenes' damping.
pub const TOLERANCE_CLOSED_LOOP: f64 = 1e-3;
/// Largest relative difference max|qdot_tpm - qdot_ss| / max(1, max|qdot_tpm|) accepted for
/// the undamped algorithms on identical stacks (exact pseudo-inverses: the two are the same
/// method; `priority` finds them equal to about 1e-11 on random stacks).
pub const TOLERANCE_SAME_STATE: f64 = 1e-8;

/// TPM against Siciliano–Slotine over all scenes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SolverComparison {
    /// Per scene and policy (`near-always`): the closed-loop max |qdot_tpm - qdot_ss| over the
    /// ticks both runs have, rad/s.
    pub closed_loop: Vec<(String, f64)>,
    /// The largest of those, and where.
    pub closed_loop_max: Option<(String, f64)>,
    /// Same-state, with the scenes' damping: max over all TPM runs, rad/s.
    pub same_state_damped: Option<f64>,
    /// Same-state, undamped: max absolute (rad/s) and relative difference.
    pub same_state_undamped_abs: Option<f64>,
    /// Same-state, undamped: the largest relative difference.
    pub same_state_undamped_rel: Option<f64>,
    /// Ticks compared in the same-state check.
    pub same_state_ticks: u64,
    /// Damped same-state differences: median and 99th percentile over all ticks, rad/s.
    pub same_state_damped_median: Option<f64>,
    /// Damped same-state difference: 99th percentile over all ticks (rad/s).
    pub same_state_damped_p99: Option<f64>,
    /// Ticks at which the damped difference exceeds [`TOLERANCE_CLOSED_LOOP`].
    pub same_state_damped_over_tolerance: usize,
    /// Undamped: ticks whose undamped command exceeds the ill-conditioning bound.
    pub ill_conditioned_ticks: u64,
    /// Undamped, over all ticks: the largest relative difference, how many ticks exceed
    /// [`TOLERANCE_SAME_STATE`] and the smallest undamped max|qdot| among them.
    pub undamped_max_rel_all: Option<f64>,
    /// Undamped: ticks whose relative difference exceeds [`TOLERANCE_SAME_STATE`].
    pub undamped_ticks_over_tolerance: u64,
    /// The smallest undamped max|q_dot| among those ticks (rad/s).
    pub undamped_over_tolerance_min_rate: f64,
    /// On those ticks, the largest task residual of the stack at the undamped solution
    /// ([`crate::ShadowStats::undamped_over_tolerance_residuals`]): its median and maximum,
    /// for (TPM, Siciliano–Slotine).
    pub undamped_over_tolerance_residual_median: [Option<f64>; 2],
    /// The maximum of the same.
    pub undamped_over_tolerance_residual_max: [Option<f64>; 2],
}

/// The q-th quantile (0..=1) of sorted values, nearest rank.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    Some(sorted[i])
}

/// Compares the TPM and Siciliano–Slotine runs of every scene and policy.
pub fn solver_comparison(runs: &[RunResult]) -> SolverComparison {
    let mut c = SolverComparison {
        undamped_over_tolerance_min_rate: f64::INFINITY,
        ..SolverComparison::default()
    };
    let mut damped = Vec::new();
    let mut residuals: Vec<[f64; 2]> = Vec::new();
    for tpm in runs.iter().filter(|r| r.solver == SolverKind::Tpm) {
        let key = format!("{}-{}", tpm.scene, tpm.policy.as_str());
        if let Some(ss) = runs.iter().find(|r| {
            r.solver == SolverKind::SicilianoSlotine
                && r.scene == tpm.scene
                && r.policy == tpm.policy
        }) && let Some(d) = max_command_difference(&tpm.trace.qdot, &ss.trace.qdot)
        {
            if c.closed_loop_max.as_ref().is_none_or(|(_, m)| d > *m) {
                c.closed_loop_max = Some((key.clone(), d));
            }
            c.closed_loop.push((key, d));
        }
        if let Some(s) = &tpm.shadow {
            let max = |a: Option<f64>, b: f64| Some(a.map_or(b, |a| a.max(b)));
            c.same_state_damped = max(c.same_state_damped, s.damped_max_abs);
            c.same_state_undamped_abs = max(c.same_state_undamped_abs, s.undamped_max_abs);
            c.same_state_undamped_rel = max(c.same_state_undamped_rel, s.undamped_max_rel);
            c.same_state_ticks += s.ticks;
            c.ill_conditioned_ticks += s.ill_conditioned_ticks;
            c.undamped_max_rel_all = max(c.undamped_max_rel_all, s.undamped_max_rel_all);
            c.undamped_ticks_over_tolerance += s.undamped_ticks_over_tolerance;
            c.undamped_over_tolerance_min_rate = c
                .undamped_over_tolerance_min_rate
                .min(s.undamped_over_tolerance_min_rate);
            damped.extend_from_slice(&s.damped);
            residuals.extend_from_slice(&s.undamped_over_tolerance_residuals);
        }
    }
    for i in 0..2 {
        let mut r: Vec<f64> = residuals.iter().map(|r| r[i]).collect();
        r.sort_by(f64::total_cmp);
        c.undamped_over_tolerance_residual_median[i] = quantile(&r, 0.5);
        c.undamped_over_tolerance_residual_max[i] = r.last().copied();
    }
    damped.sort_by(f64::total_cmp);
    c.same_state_damped_median = quantile(&damped, 0.5);
    c.same_state_damped_p99 = quantile(&damped, 0.99);
    c.same_state_damped_over_tolerance = damped
        .iter()
        .filter(|d| **d > TOLERANCE_CLOSED_LOOP)
        .count();
    c
}

/// One qualitative statement of §4, checked against the runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// "§4.1", ...
    pub section: String,
    /// What the report claims.
    pub claim: String,
    /// `None` when the runs it needs are missing.
    pub held: Option<bool>,
    /// The numbers, in words.
    pub measured: String,
}

impl Finding {
    /// `held`, `not held` or `not measured`, for the table.
    pub fn verdict(&self) -> &'static str {
        match self.held {
            Some(true) => "held",
            Some(false) => "did not hold",
            None => "not measured",
        }
    }
}

fn missing(section: &str, claim: &str, what: &str) -> Finding {
    Finding {
        section: section.into(),
        claim: claim.into(),
        held: None,
        measured: format!("missing runs: {what}"),
    }
}

const FAR_CLAIM: &str = "far: the on-danger policy gives lower joint rates than always";
const NEAR_CLAIM: &str = "near: the always policy never switches, the on-danger one does";
const ON_PATH_CLAIM: &str = "on-path: the end-effector error is orders of magnitude (>= 10x) \
     above far, and fully recovered (final < 1 mm)";
const CLUTTERED_CLAIM: &str = "the minimum distance rarely (< 10% of the time) drops below d, \
     and stays above D";

/// Joint-rate measures of a run: RMS over ticks of ||q_dot_cmd|| and the peak |q_dot_j|, rad/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    pub rms_norm: f64,
    pub peak: f64,
}

impl Rates {
    pub fn of(summary: &Summary) -> Rates {
        Rates {
            rms_norm: rms_norm(summary),
            peak: peak_rate(summary).1,
        }
    }
}

/// §4.1: held when the on-danger run has both a lower RMS joint-rate norm and a lower peak.
pub fn far_finding(always: Rates, on_danger: Rates) -> Finding {
    let held = on_danger.rms_norm < always.rms_norm && on_danger.peak < always.peak;
    Finding {
        section: "§4.1".into(),
        claim: FAR_CLAIM.into(),
        held: Some(held),
        measured: format!(
            "RMS ||q̇|| {:.4} rad/s on-danger vs {:.4} always (ratio {:.3}); peak |q̇_j| {:.4} vs {:.4} rad/s",
            on_danger.rms_norm,
            always.rms_norm,
            on_danger.rms_norm / always.rms_norm,
            on_danger.peak,
            always.peak
        ),
    }
}

/// §4.2: held when always has 0 reorderings and on-danger at least one.
pub fn near_finding(always_reorderings: u64, on_danger_reorderings: u64) -> Finding {
    Finding {
        section: "§4.2".into(),
        claim: NEAR_CLAIM.into(),
        held: Some(always_reorderings == 0 && on_danger_reorderings > 0),
        measured: format!(
            "reorderings: always {always_reorderings}, on-danger {on_danger_reorderings}"
        ),
    }
}

/// End-effector errors of one policy in the on-path and far scenes, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OnPathErrors {
    pub policy: Policy,
    pub on_path_max: f64,
    pub on_path_final: f64,
    pub far_max: f64,
}

/// §4.3: held when, for every policy, the on-path max error is at least 10 times the far one
/// and the on-path final error is below 1 mm.
pub fn on_path_finding(errors: &[OnPathErrors]) -> Finding {
    if errors.is_empty() {
        return missing("§4.3", ON_PATH_CLAIM, "on-path, far");
    }
    let mut held = true;
    let mut parts = Vec::new();
    for e in errors {
        let ratio = e.on_path_max / e.far_max;
        held &= ratio >= 10.0 && e.on_path_final < 1e-3;
        parts.push(format!(
            "{}: max {:.3e} m vs far {:.3e} m ({:.1}x, 10^{:.1}), final {:.3e} m",
            e.policy.as_str(),
            e.on_path_max,
            e.far_max,
            ratio,
            ratio.log10(),
            e.on_path_final
        ));
    }
    Finding {
        section: "§4.3".into(),
        claim: ON_PATH_CLAIM.into(),
        held: Some(held),
        measured: parts.join("; "),
    }
}

/// §4.4, one cluttered scene: held when the fraction of time the minimum distance over all
/// points is below d is under 10% and the minimum stays above D.
pub fn cluttered_finding(
    scene: &str,
    fraction_below_d: f64,
    min_distance: f64,
    critical: f64,
    dangerous: f64,
) -> Finding {
    let above = min_distance > critical;
    Finding {
        section: "§4.4".into(),
        claim: format!("{scene}: {CLUTTERED_CLAIM}"),
        held: Some(fraction_below_d < 0.1 && above),
        measured: format!(
            "below d = {dangerous} m for {:.2}% of the time; minimum {min_distance:.4} m, {} D = {critical} m",
            100.0 * fraction_below_d,
            if above { "above" } else { "not above" }
        ),
    }
}

/// Every finding, from the TPM runs.
pub fn findings(runs: &[RunResult]) -> Vec<Finding> {
    let tpm = |scene: &str, policy: Policy| {
        runs.iter()
            .find(|r| r.solver == SolverKind::Tpm && r.scene == scene && r.policy == policy)
    };
    let [far, near, on_path] = POLICY_SCENES;
    let mut out = Vec::new();
    out.push(
        match (tpm(far, Policy::Always), tpm(far, Policy::OnDanger)) {
            (Some(a), Some(o)) => far_finding(Rates::of(&a.summary), Rates::of(&o.summary)),
            _ => missing("§4.1", FAR_CLAIM, "far-always-tpm, far-on-danger-tpm"),
        },
    );
    out.push(
        match (tpm(near, Policy::Always), tpm(near, Policy::OnDanger)) {
            (Some(a), Some(o)) => near_finding(a.summary.reorderings, o.summary.reorderings),
            _ => missing("§4.2", NEAR_CLAIM, "near-always-tpm, near-on-danger-tpm"),
        },
    );
    let errors: Vec<OnPathErrors> = [Policy::Always, Policy::OnDanger]
        .into_iter()
        .filter_map(|p| {
            let (o, f) = (tpm(on_path, p)?, tpm(far, p)?);
            Some(OnPathErrors {
                policy: p,
                on_path_max: o.summary.task_error("end_effector").max,
                on_path_final: o.summary.task_error("end_effector").last,
                far_max: f.summary.task_error("end_effector").max,
            })
        })
        .collect();
    out.push(on_path_finding(&errors));
    for scene in CLUTTERED_SCENES {
        match runs
            .iter()
            .find(|r| r.solver == SolverKind::Tpm && r.scene == scene)
        {
            Some(r) => {
                let min = r
                    .trace
                    .min_distance()
                    .into_iter()
                    .filter(|d| !d.is_nan())
                    .fold(f64::INFINITY, f64::min);
                let fraction = r.time_below_dangerous() / (r.trace.len().max(1) as f64 * r.tick);
                out.push(cluttered_finding(
                    scene,
                    fraction,
                    min,
                    r.critical,
                    r.dangerous,
                ));
            }
            None => out.push(missing(
                "§4.4",
                &format!("{scene}: {CLUTTERED_CLAIM}"),
                scene,
            )),
        }
    }
    out
}

/// sqrt(sum_j rms_j^2): the RMS over ticks of ||q_dot_cmd||, rad/s.
pub fn rms_norm(s: &Summary) -> f64 {
    s.joint_rates
        .iter()
        .map(|r| r.rms * r.rms)
        .sum::<f64>()
        .sqrt()
}

/// The largest peak |q_dot_j| and its joint.
pub fn peak_rate(s: &Summary) -> (&str, f64) {
    s.joint_rates.iter().fold(("-", 0.0), |(name, peak), r| {
        if r.peak > peak {
            (r.joint.as_str(), r.peak)
        } else {
            (name, peak)
        }
    })
}

/// Header of the per-run table; the integration test parses the table by these names.
pub const RUN_COLUMNS: [&str; 17] = [
    "run",
    "min distance [m]",
    "nearest point",
    "ee max [m]",
    "ee RMS [m]",
    "ee final [m]",
    "elevation max [rad]",
    "elevation RMS [rad]",
    "elevation final [rad]",
    "peak rate [rad/s]",
    "peak joint",
    "RMS norm q̇ [rad/s]",
    "reorderings",
    "contacts",
    "time below d [s]",
    "step median [µs]",
    "ticks",
];

/// Header of the per-point table.
pub const POINT_COLUMNS: [&str; 6] = [
    "run",
    "point",
    "min distance [m]",
    "at [s]",
    "dangerous [s]",
    "critical [s]",
];

fn row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn header(columns: &[&str]) -> String {
    let names: Vec<String> = columns.iter().map(|c| c.to_string()).collect();
    let rule: Vec<String> = columns.iter().map(|_| "---".to_string()).collect();
    row(&names) + &row(&rule)
}

fn distance_cell(d: Option<f64>) -> String {
    d.map_or("-".into(), |d| format!("{d:.5}"))
}

/// The per-run row, in [`RUN_COLUMNS`] order.
pub fn run_row(run: &RunResult) -> Vec<String> {
    let s = &run.summary;
    let nearest = s
        .points
        .iter()
        .filter_map(|p| p.min_distance.map(|d| (p.name.as_str(), d)))
        .fold(None, |acc: Option<(&str, f64)>, (n, d)| match acc {
            Some((_, m)) if m <= d => acc,
            _ => Some((n, d)),
        });
    let (peak_joint, peak) = peak_rate(s);
    let (ee, elevation) = (s.task_error("end_effector"), s.task_error("elevation"));
    vec![
        run.label.clone(),
        distance_cell(nearest.map(|n| n.1)),
        nearest.map_or("-".into(), |n| n.0.to_string()),
        format!("{:.4e}", ee.max),
        format!("{:.4e}", ee.rms),
        format!("{:.4e}", ee.last),
        format!("{:.4e}", elevation.max),
        format!("{:.4e}", elevation.rms),
        format!("{:.4e}", elevation.last),
        format!("{peak:.5}"),
        peak_joint.to_string(),
        format!("{:.5}", rms_norm(s)),
        s.reorderings.to_string(),
        s.contacts.to_string(),
        format!("{:.3}", run.time_below_dangerous()),
        format!("{:.2}", s.controller_time_median_us),
        s.ticks.to_string(),
    ]
}

/// The per-point rows, in [`POINT_COLUMNS`] order.
pub fn point_rows(run: &RunResult) -> Vec<Vec<String>> {
    run.summary
        .points
        .iter()
        .map(|p| {
            vec![
                run.label.clone(),
                p.name.clone(),
                distance_cell(p.min_distance),
                p.min_distance_time
                    .map_or("-".into(), |t| format!("{t:.3}")),
                format!("{:.3}", p.time_dangerous),
                format!("{:.3}", p.time_critical),
            ]
        })
        .collect()
}

fn number(x: Option<f64>) -> String {
    x.map_or("not measured".into(), |x| format!("{x:.3e}"))
}

fn within(x: Option<f64>, tolerance: f64) -> &'static str {
    match x {
        Some(x) if x <= tolerance => "within",
        Some(_) => "NOT within",
        None => "-",
    }
}

/// How the runs carried out a reordering of the stack.
fn switch_text(runs: &[RunResult]) -> String {
    let first = runs.first().map_or(0.0, |r| r.transition);
    if runs.iter().any(|r| r.transition != first) {
        "A reordering is blended over each scene's `transition` time.".into()
    } else if first == 0.0 {
        "A reordering switches the stack at once, as in the report (`--transition instant`).".into()
    } else {
        format!(
            "A reordering blends the old order's solution into the new one's over {first} s \
             (the report switches at once)."
        )
    }
}

/// The whole of `results.md`.
pub fn results_markdown(
    runs: &[RunResult],
    comparison: &SolverComparison,
    found: &[Finding],
    figures: &[PathBuf],
    out: &Path,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# tpm report: the experiments of §4\n");
    if let Some(r) = runs.first() {
        let _ = writeln!(
            s,
            "Physics `{}`, {} runs; each run's log is `<run>.mcap` beside this file. D and d are \
             the scenes' critical and dangerous distances; distances are signed, to the \
             nearest obstacle surface. Errors: ||r_d - r_ee|| for the end-effector, |phi| for \
             the elevation. Rates are the controller's command q̇_cmd. \"time below d\" counts \
             ticks at which the smallest distance over all points is below d. \"step median\" \
             is the controller's whole step (tasks, ordering, solve, limits) per tick. {}\n",
            r.summary.physics,
            runs.len(),
            switch_text(runs)
        );
    }
    let _ = writeln!(s, "## Runs\n");
    s += &header(&RUN_COLUMNS);
    for r in runs {
        s += &row(&run_row(r));
    }
    let _ = writeln!(s, "\n## Control points\n");
    s += &header(&POINT_COLUMNS);
    for r in runs {
        for cells in point_rows(r) {
            s += &row(&cells);
        }
    }

    s += &comparison_markdown(comparison);

    let _ = writeln!(s, "\n## Findings of §4 (TPM runs)\n");
    for f in found {
        let _ = writeln!(
            s,
            "- {} {} — **{}**: {}.",
            f.section,
            f.claim,
            f.verdict(),
            f.measured
        );
    }

    let _ = writeln!(s, "\n## Figures\n");
    for f in figures {
        let name = f.strip_prefix(out).unwrap_or(f);
        let _ = writeln!(s, "- [{}]({})", name.display(), name.display());
    }
    let _ = writeln!(
        s,
        "\nSolvers: {}; policies: {}.",
        [SolverKind::Tpm, SolverKind::SicilianoSlotine]
            .map(SolverKind::as_str)
            .join(", "),
        [Policy::Always, Policy::OnDanger]
            .map(Policy::as_str)
            .join(", ")
    );
    s
}

/// The "TPM against Siciliano–Slotine" section of `results.md`.
fn comparison_markdown(comparison: &SolverComparison) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n## TPM against Siciliano–Slotine\n");
    let closed = comparison.closed_loop_max.as_ref().map(|(_, d)| *d);
    let _ = writeln!(
        s,
        "- Closed loop (each scene's TPM run against its `--solver ss` run, q̇_cmd tick by tick): \
         largest difference {} rad/s{}, {} the tolerance {:.0e} rad/s. The two runs start from \
         the same state but drift apart wherever the algorithms' damping differs, so this also \
         measures how the difference grows along the run.",
        number(closed),
        comparison
            .closed_loop_max
            .as_ref()
            .map_or(String::new(), |(k, _)| format!(" ({k})")),
        within(closed, TOLERANCE_CLOSED_LOOP),
        TOLERANCE_CLOSED_LOOP
    );
    for (k, d) in &comparison.closed_loop {
        let _ = writeln!(s, "  - {k}: {d:.3e} rad/s");
    }
    let _ = writeln!(
        s,
        "- Same state, scenes' damping (at every tick of every TPM run, Siciliano–Slotine \
         solves the identical stack; solver outputs compared, {} ticks): largest difference {} \
         rad/s (median {}, 99th percentile {}), {} the tolerance {:.0e} rad/s, exceeded at {} \
         ticks ({:.2}%). Damping acts on \
         different matrices in the two algorithms (TPM: the pivot blocks R_kk; \
         Siciliano–Slotine: the projected tasks A_k P_(k-1), whose damped pseudo-inverse also \
         makes P_k no longer a projector), so the damped solutions differ by construction.",
        comparison.same_state_ticks,
        number(comparison.same_state_damped),
        number(comparison.same_state_damped_median),
        number(comparison.same_state_damped_p99),
        within(comparison.same_state_damped, TOLERANCE_CLOSED_LOOP),
        TOLERANCE_CLOSED_LOOP,
        comparison.same_state_damped_over_tolerance,
        100.0 * comparison.same_state_damped_over_tolerance as f64
            / comparison.same_state_ticks.max(1) as f64
    );
    let _ = writeln!(
        s,
        "- Same state, undamped (exact pseudo-inverses: the same method, two algorithms): \
         relative difference max|Δq̇| / max(1, max|q̇_tpm|) at most {} over all ticks; {} \
         ticks exceed the tolerance {:.0e}{}. Over the ticks whose undamped command stays within \
         {:.0e} rad/s ({} left out): largest difference {} rad/s, relative {}, {} the \
         tolerance.",
        number(comparison.undamped_max_rel_all),
        comparison.undamped_ticks_over_tolerance,
        TOLERANCE_SAME_STATE,
        if comparison.undamped_ticks_over_tolerance > 0 {
            format!(
                ", all with an undamped command of at least {:.3e} rad/s (near-singular stacks); \
                 there the stack's largest task residual ||A_k q̇ - b_k|| at the undamped \
                 solution is {} (median; at most {}) with the TPM and {} (at most {}) with \
                 Siciliano–Slotine",
                comparison.undamped_over_tolerance_min_rate,
                number(comparison.undamped_over_tolerance_residual_median[0]),
                number(comparison.undamped_over_tolerance_residual_max[0]),
                number(comparison.undamped_over_tolerance_residual_median[1]),
                number(comparison.undamped_over_tolerance_residual_max[1]),
            )
        } else {
            String::new()
        },
        super::trace::ILL_CONDITIONED_RATE,
        comparison.ill_conditioned_ticks,
        number(comparison.same_state_undamped_abs),
        number(comparison.same_state_undamped_rel),
        within(comparison.same_state_undamped_rel, TOLERANCE_SAME_STATE),
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rates(rms_norm: f64, peak: f64) -> Rates {
        Rates { rms_norm, peak }
    }

    #[test]
    fn far_finding_needs_both_lower_rms_and_lower_peak() {
        assert_eq!(
            far_finding(rates(1.0, 2.0), rates(0.5, 1.0)).held,
            Some(true)
        );
        assert_eq!(
            far_finding(rates(1.0, 2.0), rates(0.5, 3.0)).held,
            Some(false)
        );
        assert_eq!(
            far_finding(rates(1.0, 2.0), rates(1.5, 1.0)).held,
            Some(false)
        );
        assert_eq!(
            far_finding(rates(1.0, 2.0), rates(1.0, 2.0)).held,
            Some(false)
        );
    }

    #[test]
    fn near_finding_needs_no_switch_always_and_a_switch_on_danger() {
        assert_eq!(near_finding(0, 3).held, Some(true));
        assert_eq!(near_finding(1, 3).held, Some(false));
        assert_eq!(near_finding(0, 0).held, Some(false));
        assert!(
            near_finding(0, 3)
                .measured
                .contains("always 0, on-danger 3")
        );
    }

    #[test]
    fn on_path_finding_needs_tenfold_error_and_recovery_for_every_policy() {
        let e = |max: f64, last: f64, far: f64| OnPathErrors {
            policy: Policy::Always,
            on_path_max: max,
            on_path_final: last,
            far_max: far,
        };
        assert_eq!(on_path_finding(&[e(0.1, 1e-4, 1e-3)]).held, Some(true));
        // 9.9x is not an order of magnitude.
        assert_eq!(on_path_finding(&[e(9.9e-3, 1e-4, 1e-3)]).held, Some(false));
        // Not recovered: final error of 1 mm.
        assert_eq!(on_path_finding(&[e(0.1, 1e-3, 1e-3)]).held, Some(false));
        assert_eq!(
            on_path_finding(&[e(0.1, 1e-4, 1e-3), e(0.1, 2e-3, 1e-3)]).held,
            Some(false)
        );
        assert_eq!(on_path_finding(&[]).held, None);
    }

    #[test]
    fn cluttered_finding_needs_rare_dips_below_d_and_the_minimum_above_d_critical() {
        assert_eq!(
            cluttered_finding("c", 0.05, 0.12, 0.1, 0.2).held,
            Some(true)
        );
        assert_eq!(
            cluttered_finding("c", 0.10, 0.12, 0.1, 0.2).held,
            Some(false)
        );
        assert_eq!(
            cluttered_finding("c", 0.0, 0.09, 0.1, 0.2).held,
            Some(false)
        );
        let f = cluttered_finding("c", 0.0312, 0.12, 0.1, 0.2);
        assert!(f.measured.contains("3.12%"), "{}", f.measured);
    }

    #[test]
    fn verdicts_are_spelled_for_the_reader() {
        let mut f = near_finding(0, 1);
        assert_eq!(f.verdict(), "held");
        f.held = Some(false);
        assert_eq!(f.verdict(), "did not hold");
        f.held = None;
        assert_eq!(f.verdict(), "not measured");
    }

    #[test]
    fn table_rows_have_one_cell_per_column_and_no_pipe_inside() {
        let h = header(&RUN_COLUMNS);
        let lines: Vec<&str> = h.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].matches('|').count(), RUN_COLUMNS.len() + 1);
        assert_eq!(lines[1].matches("---").count(), RUN_COLUMNS.len());
        let r = row(&["a".into(), "1.5".into()]);
        assert_eq!(r, "| a | 1.5 |\n");
    }

    #[test]
    fn column_names_hold_no_pipe_that_would_split_the_table() {
        for c in RUN_COLUMNS.iter().chain(&POINT_COLUMNS) {
            assert!(!c.contains('|'), "{c}");
        }
    }

    #[test]
    fn distance_cells_keep_a_hundredth_of_a_millimetre() {
        assert_eq!(distance_cell(Some(0.123456)), "0.12346");
        assert_eq!(distance_cell(Some(-0.0012)), "-0.00120");
        assert_eq!(distance_cell(None), "-");
    }

    #[test]
    fn within_compares_with_the_tolerance_inclusive() {
        assert_eq!(within(Some(1e-3), 1e-3), "within");
        assert_eq!(within(Some(1.1e-3), 1e-3), "NOT within");
        assert_eq!(within(None, 1e-3), "-");
    }
}
