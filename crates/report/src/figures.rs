//! The figures of §4 as PNG files: plotters draws into an RGB buffer, the `png` crate writes
//! it. Text (titles, axes, legends) uses a TrueType font found at run time (`TPM_FONT`, else
//! DejaVu Sans from Debian's fonts-dejavu-core); without one the figures are drawn unlabelled.

use super::{CLUTTERED_SCENES, POLICY_SCENES, RunResult};
use control::Policy;
use plotters::prelude::*;
use plotters::style::FontStyle;
use priority::SolverKind;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Width of every figure (px).
pub const FIGURE_WIDTH: u32 = 800;
/// Height of a one-panel figure; a figure with one panel per policy is taller.
pub const FIGURE_HEIGHT: u32 = 500;
const TWO_PANEL_HEIGHT: u32 = 800;

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: drawing the figure: {message}")]
#[non_exhaustive]
pub struct FigureError {
    /// The PNG file.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// The figures' font, chosen once per process ([`font_choice`]).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct FontChoice {
    /// The TrueType or OpenType file the figures' text uses; `None`: no font was found and the
    /// figures are drawn without text.
    pub loaded: Option<PathBuf>,
    /// `TPM_FONT` when it is set but not used, and why: it cannot be read, or it is not a font.
    pub tpm_font_passed_over: Option<(PathBuf, String)>,
}

/// Registers the font for plotters once per process: `TPM_FONT` if it is set and holds a font,
/// else the first of the default paths that does.
pub fn font_choice() -> &'static FontChoice {
    static CHOICE: OnceLock<FontChoice> = OnceLock::new();
    CHOICE.get_or_init(|| {
        let tpm_font = std::env::var_os("TPM_FONT").map(PathBuf::from);
        let mut choice = FontChoice {
            loaded: None,
            tpm_font_passed_over: None,
        };
        for (k, path) in tpm_font
            .iter()
            .cloned()
            .chain(FONT_PATHS.iter().map(PathBuf::from))
            .enumerate()
        {
            let why = match std::fs::read(&path) {
                Ok(bytes) => {
                    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                    match plotters::style::register_font("sans-serif", FontStyle::Normal, bytes) {
                        Ok(()) => {
                            choice.loaded = Some(path);
                            break;
                        }
                        Err(_) => "not a TrueType or OpenType font".to_string(),
                    }
                }
                Err(e) => format!("cannot read it ({e})"),
            };
            if k == 0 && tpm_font.is_some() {
                choice.tpm_font_passed_over = Some((path, why));
            }
        }
        choice
    })
}

/// Whether the figures can draw text ([`font_choice`] found a font).
pub fn font_loaded() -> bool {
    font_choice().loaded.is_some()
}

/// The figure files of one scene, without the folder.
pub fn figure_files(scene: &str) -> Vec<String> {
    let mut names: Vec<String> = [
        "joint-angles",
        "joint-rates",
        "distances",
        "ee-error",
        "elevation-error",
        "stack-order",
    ]
    .iter()
    .map(|q| format!("{scene}-{q}.png"))
    .collect();
    if CLUTTERED_SCENES.contains(&scene) {
        names.push(format!("{scene}-min-distance.png"));
    }
    names.push(format!("{scene}-ee-error-solvers.png"));
    names
}

/// The line colours of every figure, in the order lines take them.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn policy_color(p: Policy) -> RGBColor {
    match p {
        Policy::Always => PALETTE[3],
        Policy::OnDanger => PALETTE[0],
    }
}

/// A polyline, possibly in pieces.
struct Line {
    label: String,
    color: RGBColor,
    segments: Vec<Vec<(f64, f64)>>,
}

impl Line {
    fn new(label: impl Into<String>, color: RGBColor, t: &[f64], y: &[f64]) -> Line {
        Line {
            label: label.into(),
            color,
            segments: vec![t.iter().copied().zip(y.iter().copied()).collect()],
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum YAxis {
    Linear,
    /// log10 of the values, labelled as powers of ten.
    Log,
    /// Stack positions: y = -rank.
    Rank,
}

struct Panel {
    title: String,
    y_desc: String,
    axis: YAxis,
    lines: Vec<Line>,
    /// Horizontal reference lines: value, label.
    references: Vec<(f64, String)>,
    /// Times marked by vertical lines (reorderings).
    marks: Vec<f64>,
}

impl Panel {
    fn new(title: impl Into<String>, y_desc: impl Into<String>, axis: YAxis) -> Panel {
        Panel {
            title: title.into(),
            y_desc: y_desc.into(),
            axis,
            lines: Vec::new(),
            references: Vec::new(),
            marks: Vec::new(),
        }
    }
}

/// Values for a log axis: log10, with non-positive and tiny values raised to a floor: half the
/// 1st percentile of the positive values (so a zero error at t = 0 does not stretch the axis),
/// and never more than ten decades below the largest value.
fn log_values(lines: &mut [Line]) {
    let mut positive: Vec<f64> = lines
        .iter()
        .flat_map(|l| l.segments.iter().flatten())
        .map(|p| p.1)
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    positive.sort_by(f64::total_cmp);
    let floor = match (positive.get(positive.len() / 100), positive.last()) {
        (Some(low), Some(max)) => (0.5 * low).max(max * 1e-10),
        _ => 1e-12,
    };
    for l in lines {
        for s in &mut l.segments {
            for p in s.iter_mut() {
                p.1 = if p.1.is_nan() {
                    f64::NAN
                } else {
                    p.1.max(floor).log10()
                };
            }
        }
    }
}

/// Finite range of the data and references, padded; never empty.
fn y_range(panel: &Panel) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let values = panel
        .lines
        .iter()
        .flat_map(|l| l.segments.iter().flatten())
        .map(|p| p.1)
        .chain(panel.references.iter().map(|r| r.0));
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if panel.axis == YAxis::Rank {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1e-3)
    };
    (lo - pad, hi + pad)
}

fn draw_error(path: &Path, e: impl std::fmt::Display) -> FigureError {
    FigureError {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn y_label(axis: YAxis, v: f64) -> String {
    match axis {
        YAxis::Linear => {
            let a = v.abs();
            if a != 0.0 && !(1e-2..1e4).contains(&a) {
                format!("{v:.1e}")
            } else {
                format!("{v:.3}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_string()
            }
        }
        YAxis::Log => {
            if (v - v.round()).abs() < 1e-6 {
                format!("1e{}", v.round() as i64)
            } else {
                format!("{:.1e}", 10f64.powf(v))
            }
        }
        YAxis::Rank => {
            if (v - v.round()).abs() < 1e-6 && v.round() <= 0.0 {
                format!("{}", -(v.round() as i64))
            } else {
                String::new()
            }
        }
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    t_end: f64,
    text: bool,
) -> Result<(), String> {
    let (lo, hi) = y_range(panel);
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if text {
        builder
            .caption(&panel.title, ("sans-serif", 18))
            .x_label_area_size(36)
            .y_label_area_size(64);
    }
    let mut chart = builder
        .build_cartesian_2d(0.0..t_end.max(1e-9), lo..hi)
        .map_err(|e| e.to_string())?;
    let axis = panel.axis;
    let formatter = move |v: &f64| y_label(axis, *v);
    let x_formatter = |v: &f64| format!("{v}");
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(245, 245, 245))
        .max_light_lines(2);
    if text {
        mesh.x_desc("t [s]")
            .y_desc(panel.y_desc.as_str())
            .label_style(("sans-serif", 14))
            .x_label_formatter(&x_formatter)
            .y_label_formatter(&formatter);
        match axis {
            // A label per decade, or about six over a narrow range.
            YAxis::Log => {
                mesh.y_labels(((hi - lo).round() as usize).clamp(6, 12));
            }
            YAxis::Rank => {
                mesh.y_labels(((hi - lo).round() as usize).clamp(2, 12) + 1);
            }
            YAxis::Linear => {}
        }
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| e.to_string())?;

    for &t in &panel.marks {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(t, lo), (t, hi)],
                RGBColor(250, 160, 160).stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
    }
    for (i, (v, label)) in panel.references.iter().enumerate() {
        let color = if i == 0 { BLACK } else { RGBColor(90, 90, 90) };
        let series = chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, *v), (t_end, *v)],
                8,
                6,
                color.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
        if text {
            series.label(label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
    }
    for line in &panel.lines {
        let style = line.color.stroke_width(2);
        let mut labelled = false;
        for segment in &line.segments {
            let points = segment.iter().copied().filter(|p| p.1.is_finite());
            let series = chart
                .draw_series(LineSeries::new(points, style))
                .map_err(|e| e.to_string())?;
            if text && !labelled {
                labelled = true;
                series
                    .label(line.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
        if text && !labelled {
            chart
                .draw_series(LineSeries::new(std::iter::empty(), style))
                .map_err(|e| e.to_string())?
                .label(format!("{} (never in the stack)", line.label))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    if text {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Draws `panels` stacked vertically into a PNG at `path`, with text when a font is loaded.
fn draw_figure(path: &Path, panels: Vec<Panel>, t_end: f64) -> Result<(), FigureError> {
    draw_figure_with(path, panels, t_end, font_loaded())
}

fn draw_figure_with(
    path: &Path,
    mut panels: Vec<Panel>,
    t_end: f64,
    text: bool,
) -> Result<(), FigureError> {
    for p in &mut panels {
        if p.axis == YAxis::Log {
            log_values(&mut p.lines);
        }
    }
    let height = if panels.len() > 1 {
        TWO_PANEL_HEIGHT
    } else {
        FIGURE_HEIGHT
    };
    let (w, h) = (FIGURE_WIDTH, height);
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (area, panel) in areas.iter().zip(&panels) {
            draw_panel(area, panel, t_end, text).map_err(|e| draw_error(path, e))?;
        }
        root.present().map_err(|e| draw_error(path, e))?;
    }
    write_png(path, &buffer, w, h)
}

/// Writes an 8-bit RGB buffer of `w` x `h` pixels to `path` as PNG.
pub fn write_png(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<(), FigureError> {
    let file = std::fs::File::create(path).map_err(|e| draw_error(path, e))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| draw_error(path, e))?;
    writer
        .write_image_data(rgb)
        .map_err(|e| draw_error(path, e))?;
    writer.finish().map_err(|e| draw_error(path, e))
}

fn panel_title(run: &RunResult, what: &str) -> String {
    format!(
        "{} — {what}, {} policy (TPM)",
        run.scene,
        run.policy.as_str()
    )
}

/// One panel per run: one line per joint / point / task.
fn per_run_panels(
    runs: &[&RunResult],
    what: &str,
    y_desc: &str,
    axis: YAxis,
    fill: &dyn Fn(&RunResult, &mut Panel),
) -> Vec<Panel> {
    runs.iter()
        .map(|r| {
            let mut p = Panel::new(panel_title(r, what), y_desc, axis);
            fill(r, &mut p);
            p
        })
        .collect()
}

/// One panel with a line per run (the policies overlaid).
fn overlay_panel(
    scene: &str,
    runs: &[&RunResult],
    what: &str,
    y_desc: &str,
    axis: YAxis,
    series: &dyn Fn(&RunResult) -> Vec<f64>,
) -> Panel {
    let mut p = Panel::new(
        format!(
            "{scene} — {what} (TPM{})",
            if runs.len() > 1 {
                ", both policies"
            } else {
                ""
            }
        ),
        y_desc,
        axis,
    );
    for r in runs {
        p.lines.push(Line::new(
            r.policy.as_str(),
            policy_color(r.policy),
            &r.trace.t,
            &series(r),
        ));
    }
    p
}

fn thresholds(r: &RunResult) -> Vec<(f64, String)> {
    vec![
        (r.critical, format!("D = {} m", r.critical)),
        (r.dangerous, format!("d = {} m", r.dangerous)),
    ]
}

/// Every figure of every scene, from the TPM runs; returns the files written.
pub(super) fn draw_all(out: &Path, runs: &[RunResult]) -> Result<Vec<PathBuf>, FigureError> {
    let mut written = Vec::new();
    let scenes = POLICY_SCENES.iter().chain(CLUTTERED_SCENES.iter());
    for scene in scenes {
        let mut of_scene: Vec<&RunResult> = runs
            .iter()
            .filter(|r| r.solver == SolverKind::Tpm && r.scene == *scene && !r.trace.is_empty())
            .collect();
        if of_scene.is_empty() {
            continue;
        }
        of_scene.sort_by_key(|r| r.policy != Policy::Always);
        let t_end = of_scene
            .iter()
            .filter_map(|r| r.trace.t.last())
            .fold(0.0f64, |a, b| a.max(*b));
        let names = figure_files(scene);
        let mut figures = scene_figures(scene, &of_scene);
        figures.push(vec![solver_panel(scene, &of_scene, runs)]);
        for (i, panels) in figures.into_iter().enumerate() {
            let file = out.join(&names[i]);
            draw_figure(&file, panels, t_end)?;
            written.push(file);
        }
    }
    Ok(written)
}

/// The figures of one scene's TPM runs, in [`figure_files`] order (Figs. 3-7, the stack
/// order, and for the cluttered scenes Figs. 9-10), the solver comparison left out.
fn scene_figures(scene: &str, of_scene: &[&RunResult]) -> Vec<Vec<Panel>> {
    let joints = |r: &RunResult, p: &mut Panel, series: &[Vec<f64>]| {
        for (j, (name, y)) in r.trace.joint_names.iter().zip(series).enumerate() {
            p.lines.push(Line::new(
                name.as_str(),
                PALETTE[j % PALETTE.len()],
                &r.trace.t,
                y,
            ));
        }
    };
    let figures: Vec<Vec<Panel>> = vec![
        // Fig. 3
        per_run_panels(
            of_scene,
            "joint angles",
            "q [rad]",
            YAxis::Linear,
            &|r, p| joints(r, p, &r.trace.q),
        ),
        // Fig. 4
        per_run_panels(
            of_scene,
            "joint rates",
            "q̇_cmd [rad/s]",
            YAxis::Linear,
            &|r, p| joints(r, p, &r.trace.qdot),
        ),
        // Fig. 5
        per_run_panels(
            of_scene,
            "control-point distances",
            "distance to nearest obstacle [m]",
            YAxis::Linear,
            &|r, p| {
                p.references = thresholds(r);
                for (i, (name, d)) in r
                    .trace
                    .point_names
                    .iter()
                    .zip(&r.trace.distance)
                    .enumerate()
                {
                    p.lines.push(Line::new(
                        name.as_str(),
                        PALETTE[i % PALETTE.len()],
                        &r.trace.t,
                        d,
                    ));
                }
            },
        ),
        // Fig. 6
        vec![overlay_panel(
            scene,
            of_scene,
            "end-effector task error",
            "||r_d - r_ee|| [m]",
            YAxis::Log,
            &|r| r.trace.task_error("end_effector").to_vec(),
        )],
        // Fig. 7
        vec![overlay_panel(
            scene,
            of_scene,
            "elevation task error",
            "|phi| [rad]",
            YAxis::Log,
            &|r| r.trace.task_error("elevation").to_vec(),
        )],
        per_run_panels(
            of_scene,
            "priority stack order (red: reorderings)",
            "stack position (0 = highest)",
            YAxis::Rank,
            &|r, p| {
                p.marks = r.trace.reorder_times();
                for (k, name) in r.trace.task_names.iter().enumerate() {
                    p.lines.push(Line {
                        label: name.clone(),
                        color: PALETTE[k % PALETTE.len()],
                        segments: rank_segments(&r.trace.t, &r.trace.rank[k]),
                    });
                }
            },
        ),
    ];
    let mut figures = figures;
    if CLUTTERED_SCENES.contains(&scene) {
        // Figs. 9-10
        let mut p = overlay_panel(
            scene,
            of_scene,
            "minimum distance over all obstacles and points",
            "min distance [m]",
            YAxis::Linear,
            &|r| r.trace.min_distance(),
        );
        p.references = thresholds(of_scene[0]);
        figures.push(vec![p]);
    }
    figures
}

/// The end-effector error of TPM and Siciliano–Slotine in closed loop, per policy.
fn solver_panel(scene: &str, of_scene: &[&RunResult], runs: &[RunResult]) -> Panel {
    // TPM against Siciliano–Slotine in closed loop.
    let mut p = Panel::new(
        format!("{scene} — end-effector task error, TPM and Siciliano–Slotine"),
        "||r_d - r_ee|| [m]",
        YAxis::Log,
    );
    for r in of_scene {
        let ss = runs.iter().find(|s| {
            s.solver == SolverKind::SicilianoSlotine && s.scene == r.scene && s.policy == r.policy
        });
        let colors = match r.policy {
            Policy::Always => (PALETTE[3], PALETTE[1]),
            Policy::OnDanger => (PALETTE[0], PALETTE[2]),
        };
        let name = r.policy.as_str();
        p.lines.push(Line::new(
            format!("{name}, TPM"),
            colors.0,
            &r.trace.t,
            r.trace.task_error("end_effector"),
        ));
        if let Some(ss) = ss {
            p.lines.push(Line::new(
                format!("{name}, Siciliano–Slotine"),
                colors.1,
                &ss.trace.t,
                ss.trace.task_error("end_effector"),
            ));
        }
    }
    p
}

/// The pieces of a task's rank line, y = -rank, broken where the task is out of the stack.
/// A rank change draws a vertical step at the tick it happens.
fn rank_segments(t: &[f64], rank: &[Option<u8>]) -> Vec<Vec<(f64, f64)>> {
    let mut segments: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut previous: Option<u8> = None;
    for (&t, &r) in t.iter().zip(rank) {
        match r {
            Some(r) => {
                if let Some(p) = previous
                    && p != r
                {
                    current.push((t, -f64::from(p)));
                }
                current.push((t, -f64::from(r)));
            }
            None => {
                if !current.is_empty() {
                    segments.push(std::mem::take(&mut current));
                }
            }
        }
        previous = r;
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_segments_break_outside_the_stack_and_step_on_a_change() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let rank = [Some(2), Some(1), None, None, Some(3)];
        let s = rank_segments(&t, &rank);
        assert_eq!(
            s,
            vec![
                vec![(0.0, -2.0), (1.0, -2.0), (1.0, -1.0)],
                vec![(4.0, -3.0)]
            ]
        );
        assert!(rank_segments(&t, &[None; 5]).is_empty());
    }

    #[test]
    fn log_axis_labels_show_the_values_not_their_logarithms() {
        assert_eq!(y_label(YAxis::Log, -3.0), "1e-3");
        assert_eq!(y_label(YAxis::Log, -2.5), "3.2e-3");
        assert_eq!(y_label(YAxis::Rank, -2.0), "2");
        assert_eq!(y_label(YAxis::Rank, 1.0), "");
        assert_eq!(y_label(YAxis::Linear, 0.25), "0.25");
        assert_eq!(y_label(YAxis::Linear, 2e-4), "2.0e-4");
    }

    #[test]
    fn log_values_raise_zeros_to_half_the_smallest_percentile() {
        let mut lines = vec![Line::new("x", BLACK, &[0.0, 1.0, 2.0], &[1e-2, 0.0, 1e-5])];
        log_values(&mut lines);
        let y: Vec<f64> = lines[0].segments[0].iter().map(|p| p.1).collect();
        assert!((y[0] + 2.0).abs() < 1e-12);
        assert!((y[1] - (0.5e-5f64).log10()).abs() < 1e-12);
        assert!((y[2] + 5.0).abs() < 1e-12);
        // Never more than ten decades below the peak.
        let mut lines = vec![Line::new("x", BLACK, &[0.0, 1.0], &[1.0, 1e-15])];
        log_values(&mut lines);
        assert!((lines[0].segments[0][1].1 + 10.0).abs() < 1e-12);
    }

    #[test]
    fn figures_are_named_per_scene_and_quantity() {
        assert_eq!(figure_files("near").len(), 7);
        assert!(figure_files("cluttered-2").contains(&"cluttered-2-min-distance.png".to_string()));
    }

    #[test]
    fn without_a_font_a_figure_is_still_drawn_without_text() {
        let dir = std::env::temp_dir().join(format!("tpm-fig-nofont-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.png");
        let mut panels = Vec::new();
        for axis in [YAxis::Linear, YAxis::Log] {
            let mut p = Panel::new("t", "y", axis);
            p.lines
                .push(Line::new("a", BLACK, &[0.0, 1.0], &[1e-3, 1.0]));
            p.references.push((0.5, "ref".into()));
            p.marks.push(0.5);
            panels.push(p);
        }
        draw_figure_with(&path, panels, 1.0, false).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(
            u32::from_be_bytes(bytes[20..24].try_into().unwrap()),
            TWO_PANEL_HEIGHT
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_figure_is_a_png_of_the_stated_size() {
        let dir = std::env::temp_dir().join(format!("tpm-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.png");
        let mut p = Panel::new("t", "y", YAxis::Linear);
        p.lines
            .push(Line::new("a", BLACK, &[0.0, 1.0], &[0.0, 1.0]));
        draw_figure(&path, vec![p], 1.0).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big-endian, at bytes 16..24.
        assert_eq!(
            u32::from_be_bytes(bytes[16..20].try_into().unwrap()),
            FIGURE_WIDTH
        );
        assert_eq!(
            u32::from_be_bytes(bytes[20..24].try_into().unwrap()),
            FIGURE_HEIGHT
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
