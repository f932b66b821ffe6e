//! Figures as PNG and SVG: reward curves (paper Figures 5, 7, 8), normalised task
//! indicators (paper Figure 6) and, for runs trained with diagnostics, the critics'
//! disagreement, `Q_mean` and TD error over training (from each run's `rounds.csv`), and for
//! runs with value measurements the bias of the critics against Monte-Carlo returns
//! (`values.csv`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use image::codecs::png::PngEncoder;
use image::{ColorType, ImageEncoder, ImageError};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::configs::compare_labels;
use crate::error::ReportError;
use crate::runs::{self, AgentCurves, Indicator};
use crate::stats;
use crate::windows::RunWindows;

/// z-value of the two-sided 95% normal band drawn around each curve.
const Z95: f64 = 1.959_963_984_540_054;

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A curve for one label: per x, the mean across seeds and a 95% band.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The algorithm variant.
    pub label: String,
    /// `(episode, mean, lo, hi)`; `lo == hi == mean` where only one seed reaches that episode.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// Runs of one figure: same experiment, scenario and agent count.
#[derive(Debug, Clone)]
pub struct FigureGroup<'a> {
    /// Experiment name.
    pub experiment: String,
    /// Scenario name.
    pub scenario: String,
    /// Main team size, when given.
    pub agents: Option<i64>,
    /// The runs, any label.
    pub runs: Vec<&'a RunWindows>,
}

impl FigureGroup<'_> {
    fn stem(&self, kind: &str) -> String {
        let mut s = format!(
            "fig_{kind}_{}_{}",
            crate::tables::file_stem(&self.experiment),
            crate::tables::file_stem(&self.scenario)
        );
        if let Some(k) = self.agents {
            s.push_str(&format!("_agents{k}"));
        }
        s
    }

    fn title(&self) -> String {
        let mut t = self.scenario.clone();
        if let Some(k) = self.agents {
            t.push_str(&format!(", {k} agents"));
        }
        if !self.experiment.is_empty() {
            t.push_str(&format!(" ({})", self.experiment));
        }
        t
    }

    fn labels(&self) -> Vec<String> {
        let mut labels: Vec<String> = Vec::new();
        for r in &self.runs {
            if !labels.contains(&r.config.label) {
                labels.push(r.config.label.clone());
            }
        }
        labels.sort_by(|a, b| compare_labels(a, b));
        labels
    }
}

/// Groups runs by (experiment, scenario, agents), in order.
pub fn figure_groups(runs: &[RunWindows]) -> Vec<FigureGroup<'_>> {
    let mut map: BTreeMap<(String, String, Option<i64>), Vec<&RunWindows>> = BTreeMap::new();
    for r in runs {
        let c = &r.config;
        map.entry((c.experiment.clone(), c.scenario.clone(), c.agents))
            .or_default()
            .push(r);
    }
    map.into_iter()
        .map(|((experiment, scenario, agents), runs)| FigureGroup {
            experiment,
            scenario,
            agents,
            runs,
        })
        .collect()
}

/// Combines per-seed curves `(x, y)` into a mean curve with a 95% band
/// `mean ± 1.96 · s / √n` (`s` the sample STD across the seeds that reach x).
pub fn combine_seeds(per_seed: &[Vec<(f64, f64)>]) -> Vec<(f64, f64, f64, f64)> {
    let mut at: BTreeMap<u64, (f64, Vec<f64>)> = BTreeMap::new();
    for curve in per_seed {
        for &(x, y) in curve.iter().filter(|(_, y)| y.is_finite()) {
            at.entry(x.to_bits()).or_insert((x, Vec::new())).1.push(y);
        }
    }
    let mut points: Vec<(f64, f64, f64, f64)> = at
        .into_values()
        .filter_map(|(x, ys)| {
            let m = stats::mean(&ys)?;
            let n = ys.len() as f64;
            let half = if ys.len() < 2 {
                0.0
            } else {
                let var = ys.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / (n - 1.0);
                Z95 * (var / n).sqrt()
            };
            Some((x, m, m - half, m + half))
        })
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points
}

/// Reward curves of a group: window means of `return_all` per label, across seeds.
pub fn reward_curves(group: &FigureGroup<'_>) -> Vec<Curve> {
    group
        .labels()
        .into_iter()
        .map(|label| {
            let per_seed: Vec<Vec<(f64, f64)>> = group
                .runs
                .iter()
                .filter(|r| r.config.label == label)
                .map(|r| r.curve(|w| Some(w.return_all)))
                .collect();
            Curve {
                points: combine_seeds(&per_seed),
                label,
            }
        })
        .collect()
}

/// Indicator curves of a group, per indicator that is present with a finite non-zero window mean
/// somewhere, each min–max normalised to [0, 1] over all its labels' points (a constant
/// indicator maps to 0.5).
pub fn indicator_curves(group: &FigureGroup<'_>) -> Vec<(Indicator, Vec<Curve>)> {
    let labels = group.labels();
    Indicator::ALL
        .iter()
        .filter_map(|&ind| {
            let nonzero = group.runs.iter().any(|r| {
                r.indicator_index(ind).is_some_and(|i| {
                    r.all
                        .iter()
                        .chain(&r.after)
                        .any(|w| w.indicators[i].is_finite() && w.indicators[i] != 0.0)
                })
            });
            if !nonzero {
                return None;
            }
            let mut curves: Vec<Curve> = labels
                .iter()
                .map(|label| {
                    let per_seed: Vec<Vec<(f64, f64)>> = group
                        .runs
                        .iter()
                        .filter(|r| &r.config.label == label)
                        .filter_map(|r| {
                            let i = r.indicator_index(ind)?;
                            Some(r.curve(|w| Some(w.indicators[i])))
                        })
                        .collect();
                    Curve {
                        label: label.clone(),
                        points: combine_seeds(&per_seed),
                    }
                })
                .filter(|c| !c.points.is_empty())
                .collect();
            normalise(&mut curves);
            Some((ind, curves))
        })
        .collect()
}

fn normalise(curves: &mut [Curve]) {
    let ys = || curves.iter().flat_map(|c| c.points.iter().map(|p| p.1));
    let lo = ys().fold(f64::INFINITY, f64::min);
    let hi = ys().fold(f64::NEG_INFINITY, f64::max);
    let scale = |y: f64| {
        if hi > lo {
            ((y - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.5
        }
    };
    for c in curves.iter_mut() {
        for p in c.points.iter_mut() {
            let y = scale(p.1);
            *p = (p.0, y, y, y);
        }
    }
}

fn ensure_font() -> Result<(), String> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            register_font("sans-serif", style, dejavu::sans::regular())
                .map_err(|_| "the bundled DejaVu Sans font could not be loaded".to_string())?;
        }
        Ok(())
    })
    .clone()
}

trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Draws `figure` as `<stem>.png` and `<stem>.svg` in `out_dir`. Both are drawn in memory and
/// written through [`durable`], so a full disk or a kill never leaves part of a figure under
/// its name, and a failed write says which file and why.
fn save<F: Figure>(figure: &F, out_dir: &Path, stem: &str) -> Result<Vec<PathBuf>, ReportError> {
    let png = out_dir.join(format!("{stem}.png"));
    let svg = out_dir.join(format!("{stem}.svg"));
    let fail = |path: &Path| {
        let path = path.to_path_buf();
        move |message: String| ReportError::Plot { path, message }
    };
    ensure_font().map_err(fail(&png))?;
    let (width, height) = figure.size();
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        figure.draw(&root).map_err(fail(&png))?;
        root.present().map_err(|e| fail(&png)(e.to_string()))?;
    }
    durable::write_with(&png, |w| {
        PngEncoder::new(w)
            .write_image(&pixels, width, height, ColorType::Rgb8)
            .map_err(|e| match e {
                ImageError::IoError(e) => e,
                other => std::io::Error::other(other),
            })
    })?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (width, height)).into_drawing_area();
        figure.draw(&root).map_err(fail(&svg))?;
        root.present().map_err(|e| fail(&svg)(e.to_string()))?;
    }
    durable::write(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    } else {
        (lo - 1.0, hi + 1.0)
    }
}

fn x_range(curves: &[Curve]) -> (f64, f64) {
    let xs = || curves.iter().flat_map(|c| c.points.iter().map(|p| p.0));
    let lo = xs().fold(f64::INFINITY, f64::min);
    let hi = xs().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        (0.0, 1.0)
    } else if hi > lo {
        (lo, hi)
    } else {
        (lo - 1.0, hi + 1.0)
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    curves: &[Curve],
    y_range: (f64, f64),
    legend: bool,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (x0, x1) = x_range(curves);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y_range.0..y_range.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    for (i, curve) in curves.iter().enumerate() {
        let c = color(i);
        if curve.points.iter().any(|p| p.3 > p.2) {
            let mut band: Vec<(f64, f64)> = curve.points.iter().map(|p| (p.0, p.3)).collect();
            band.extend(curve.points.iter().rev().map(|p| (p.0, p.2)));
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
                .map_err(err)?;
        }
        // Width 1: wider polylines get miter spikes at the sharp turns of noisy window curves.
        chart
            .draw_series(LineSeries::new(
                curve.points.iter().map(|p| (p.0, p.1)),
                c.stroke_width(1),
            ))
            .map_err(err)?
            .label(curve.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    if legend && !curves.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

struct RewardFigure {
    title: String,
    window: usize,
    curves: Vec<Curve>,
}

impl Figure for RewardFigure {
    fn size(&self) -> (u32, u32) {
        (960, 600)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let ys = || self.curves.iter().flat_map(|c| c.points.iter());
        let lo = ys().map(|p| p.2).fold(f64::INFINITY, f64::min);
        let hi = ys().map(|p| p.3).fold(f64::NEG_INFINITY, f64::max);
        let caption = format!(
            "{}: {}-episode window mean, mean of seeds with 95% band",
            self.title, self.window
        );
        draw_panel(
            root,
            &caption,
            "all-agent summed return",
            &self.curves,
            padded(lo, hi),
            true,
        )
    }
}

struct IndicatorFigure {
    title: String,
    panels: Vec<(Indicator, Vec<Curve>)>,
}

impl Figure for IndicatorFigure {
    fn size(&self) -> (u32, u32) {
        (420 * self.panels.len().max(1) as u32, 460)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let panels: Vec<(&str, &[Curve], (f64, f64))> = self
            .panels
            .iter()
            .map(|(ind, curves)| (ind.column(), curves.as_slice(), (-0.02, 1.02)))
            .collect();
        draw_panel_row(
            root,
            &format!("{}: task indicators, normalised to [0, 1]", self.title),
            "normalised window mean",
            &panels,
        )
    }
}

/// A titled row of panels `(caption, curves, y range)`, the legend in the first.
fn draw_panel_row<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    panels: &[(&str, &[Curve], (f64, f64))],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 18))
        .map_err(|e| e.to_string())?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (i, ((caption, curves, range), area)) in panels.iter().zip(areas.iter()).enumerate() {
        draw_panel(area, caption, y_desc, curves, *range, i == 0)?;
    }
    Ok(())
}

/// One row of an interval figure: a name, the estimate, its 95% interval and a colour index.
type IntervalRow = (String, f64, f64, f64, usize);

fn draw_intervals<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    x_desc: &str,
    rows: &[IntervalRow],
    x_range: (f64, f64),
    reference: Option<f64>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let n = rows.len().max(1) as i32;
    // The first row on top.
    let names: Vec<String> = rows.iter().rev().map(|r| r.0.clone()).collect();
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(230)
        .build_cartesian_2d(x_range.0..x_range.1, (0..n).into_segmented())
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_desc(x_desc)
        .y_labels(rows.len().max(1))
        .y_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => names.get(*i as usize).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    if let Some(x) = reference {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x, SegmentValue::Exact(0)), (x, SegmentValue::Exact(n))],
                BLACK.mix(0.5).stroke_width(1),
            )))
            .map_err(err)?;
    }
    for (i, (_, value, lo, hi, colour)) in rows.iter().enumerate() {
        let y = SegmentValue::CenterOf(n - 1 - i as i32);
        let c = color(*colour);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(*lo, y.clone()), (*hi, y.clone())],
                c.stroke_width(3),
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Circle::new((*value, y), 5, c.filled())))
            .map_err(err)?;
    }
    Ok(())
}

struct RobustFigure {
    title: String,
    /// Per group: the panel caption and its IQM rows.
    iqm: Vec<(String, Vec<IntervalRow>)>,
    /// P(improvement) rows over all groups.
    improvement: Vec<IntervalRow>,
}

impl RobustFigure {
    fn columns(&self) -> usize {
        self.iqm.len().clamp(1, 3)
    }

    fn iqm_rows(&self) -> usize {
        self.iqm.len().div_ceil(self.columns()).max(1)
    }

    fn panel_height(&self) -> u32 {
        let most = self.iqm.iter().map(|(_, r)| r.len()).max().unwrap_or(1);
        120 + 34 * most as u32
    }

    fn improvement_height(&self) -> u32 {
        120 + 28 * self.improvement.len().max(1) as u32
    }
}

impl Figure for RobustFigure {
    fn size(&self) -> (u32, u32) {
        let width = (560 * self.columns() as u32).max(900);
        let height = 40 + self.panel_height() * self.iqm_rows() as u32 + self.improvement_height();
        (width, height)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root
            .titled(&self.title, ("sans-serif", 18))
            .map_err(|e| e.to_string())?;
        let split = self.panel_height() * self.iqm_rows() as u32;
        let (top, bottom) = root.split_vertically(split);
        let panels = top.split_evenly((self.iqm_rows(), self.columns()));
        for ((caption, rows), area) in self.iqm.iter().zip(panels.iter()) {
            let lo = rows.iter().map(|r| r.2).fold(f64::INFINITY, f64::min);
            let hi = rows.iter().map(|r| r.3).fold(f64::NEG_INFINITY, f64::max);
            draw_intervals(
                area,
                caption,
                "IQM of the runs' mean return",
                rows,
                padded(lo, hi),
                None,
            )?;
        }
        if !self.improvement.is_empty() {
            draw_intervals(
                &bottom,
                "probability of improvement over MADDPG (0.5: no difference)",
                "P(algorithm > MADDPG)",
                &self.improvement,
                (-0.02, 1.02),
                Some(0.5),
            )?;
        }
        Ok(())
    }
}

/// Writes one figure per experiment (`fig_stats_<experiment>`): the IQM with its 95% interval per
/// configuration, a panel per scenario (and agents), and P(improvement over MADDPG) with its
/// interval per configuration.
pub fn write_robust_figures(
    rows: &[crate::robust::RobustRow],
    out_dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    let mut experiments: Vec<&str> = Vec::new();
    for r in rows {
        if !experiments.contains(&r.key.experiment.as_str()) {
            experiments.push(&r.key.experiment);
        }
    }
    for exp in experiments {
        let mut labels: Vec<&str> = Vec::new();
        for r in rows.iter().filter(|r| r.key.experiment == exp) {
            if !labels.contains(&r.key.label.as_str()) {
                labels.push(&r.key.label);
            }
        }
        labels.sort_by(|a, b| compare_labels(a, b));
        let colour = |label: &str| labels.iter().position(|l| *l == label).unwrap_or(0);
        let mut groups: Vec<(String, Vec<IntervalRow>)> = Vec::new();
        let mut improvement = Vec::new();
        for r in rows.iter().filter(|r| r.key.experiment == exp) {
            let mut group = r.key.scenario.clone();
            if let Some(a) = r.key.agents {
                group.push_str(&format!(", {a} agents"));
            }
            let c = colour(&r.key.label);
            let iqm_row = (r.key.label.clone(), r.iqm.value, r.iqm.lo, r.iqm.hi, c);
            match groups.iter_mut().find(|(g, _)| *g == group) {
                Some((_, list)) => list.push(iqm_row),
                None => groups.push((group.clone(), vec![iqm_row])),
            }
            if let Some(p) = r.improvement {
                let name = format!("{group}: {}", r.key.label);
                improvement.push((name, p.value, p.lo, p.hi, c));
            }
        }
        let name = if exp.is_empty() { "runs" } else { exp };
        let fig = RobustFigure {
            title: format!(
                "{name}: IQM and probability of improvement, 95% stratified bootstrap intervals"
            ),
            iqm: groups,
            improvement,
        };
        let stem = format!("fig_stats_{}", crate::tables::file_stem(exp));
        files.extend(save(&fig, out_dir, &stem)?);
    }
    Ok(files)
}

/// A per-agent log of a run that the report draws, a panel per column: the mean over the
/// agents the run's algorithm trains ([`runs::algorithm_team`]) at each logged episode, with a
/// band over seeds.
pub struct AgentLog {
    /// The file in the run directory.
    pub file: &'static str,
    /// What the figure shows, for its title.
    pub what: &'static str,
    /// The figure kind in the file name (`fig_<kind>_…`).
    pub kind: &'static str,
    /// The columns drawn, each with its panel caption.
    pub columns: &'static [(&'static str, &'static str)],
}

/// The critics' diagnostics of runs trained with `diagnostics` (`rounds.csv`): the critics'
/// disagreement, `Q_mean`, `|y − Q_mean|` and the spread of the targets `y` over the batch.
pub const DIAGNOSTICS: AgentLog = AgentLog {
    file: "rounds.csv",
    what: "critic diagnostics",
    kind: "diagnostics",
    columns: &[
        ("disagreement", "disagreement"),
        ("q_mean", "q_mean"),
        ("td_abs", "td_abs"),
        ("y_std", "y_std"),
    ],
};

/// The value measurements of runs trained with `value_every` (`values.csv`): the bias of
/// `Q_mean` and of a single critic against the Monte-Carlo return, the spread of the error,
/// and the critics' disagreement at the measured states.
pub const VALUES: AgentLog = AgentLog {
    file: "values.csv",
    what: "value estimates against Monte-Carlo returns",
    kind: "values",
    columns: &[
        ("bias", "bias: Q_mean − G"),
        ("q0_bias", "one critic: Q_1 − G"),
        ("error_std", "std of Q_mean − G"),
        ("disagreement", "disagreement: std_j Q_j"),
    ],
};

/// The periodic evaluations of runs trained with `eval_every` (`evaluations.csv`, one row
/// per evaluation): the returns of the deterministic policies.
pub const EVALUATIONS: AgentLog = AgentLog {
    file: "evaluations.csv",
    what: "returns of the deterministic policies in the periodic evaluations",
    kind: "eval",
    columns: &[
        ("return_all", "all-agent return"),
        ("return_adversaries", "adversaries' return"),
        ("return_good", "good agents' return"),
    ],
};

impl AgentLog {
    /// A run's curves of this log (`None` where it has none).
    pub fn of_run(&self, dir: &Path) -> Option<AgentCurves> {
        let columns: Vec<&str> = self.columns.iter().map(|c| c.0).collect();
        runs::agent_means(dir, self.file, &columns, runs::algorithm_team(dir))
    }

    /// The curves of a group: per column, one curve per label across the seeds whose run
    /// directories have the log (empty when none has).
    pub fn curves(&self, group: &FigureGroup<'_>) -> Vec<(&'static str, Vec<Curve>)> {
        let per_run: Vec<(&str, AgentCurves)> = group
            .runs
            .iter()
            .filter_map(|r| Some((r.config.label.as_str(), self.of_run(&r.dir)?)))
            .collect();
        if per_run.is_empty() {
            return Vec::new();
        }
        self.columns
            .iter()
            .enumerate()
            .map(|(k, &(_, caption))| {
                let curves: Vec<Curve> = group
                    .labels()
                    .into_iter()
                    .map(|label| {
                        let per_seed: Vec<Vec<(f64, f64)>> = per_run
                            .iter()
                            .filter(|(l, _)| *l == label)
                            .map(|(_, c)| c[k].clone())
                            .collect();
                        Curve {
                            points: combine_seeds(&per_seed),
                            label,
                        }
                    })
                    .filter(|c| !c.points.is_empty())
                    .collect();
                (caption, curves)
            })
            .filter(|(_, curves)| !curves.is_empty())
            .collect()
    }
}

struct AgentLogFigure {
    title: String,
    panels: Vec<(&'static str, Vec<Curve>)>,
}

impl Figure for AgentLogFigure {
    fn size(&self) -> (u32, u32) {
        (420 * self.panels.len().max(1) as u32, 460)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let panels: Vec<(&str, &[Curve], (f64, f64))> = self
            .panels
            .iter()
            .map(|(name, curves)| {
                let ys = || {
                    curves
                        .iter()
                        .flat_map(|c| c.points.iter().flat_map(|p| [p.2, p.3]))
                };
                let lo = ys().fold(f64::INFINITY, f64::min);
                let hi = ys().fold(f64::NEG_INFINITY, f64::max);
                (*name, curves.as_slice(), padded(lo, hi))
            })
            .collect();
        draw_panel_row(
            root,
            &self.title,
            "mean over the algorithm's agents",
            &panels,
        )
    }
}

/// Writes the reward-curve and indicator figures of every group; returns the files written.
pub fn write_figures(
    runs: &[RunWindows],
    window: usize,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    for group in figure_groups(runs) {
        let reward = RewardFigure {
            title: group.title(),
            window,
            curves: reward_curves(&group),
        };
        files.extend(save(&reward, out_dir, &group.stem("curves"))?);
        let panels = indicator_curves(&group);
        if !panels.is_empty() {
            let fig = IndicatorFigure {
                title: group.title(),
                panels,
            };
            files.extend(save(&fig, out_dir, &group.stem("indicators"))?);
        }
        for log in [&DIAGNOSTICS, &VALUES, &EVALUATIONS] {
            let panels = log.curves(&group);
            if !panels.is_empty() {
                let fig = AgentLogFigure {
                    title: format!("{}: {} ({})", group.title(), log.what, log.file),
                    panels,
                };
                files.extend(save(&fig, out_dir, &group.stem(log.kind))?);
            }
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_runs_logs_are_the_means_over_the_algorithms_agents_per_episode() {
        let dir = std::env::temp_dir().join(format!("report-rounds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(DIAGNOSTICS.of_run(&dir), None);
        std::fs::write(
            dir.join("rounds.csv"),
            "episode,agent,team,update,q_mean,disagreement,td_abs\n\
             99,a,good,3,1.0,0.5,2\n99,b,good,3,3.0,,4\n99,c,adversaries,3,9,9,9\n\
             199,a,good,7,2.0,0.25,1\n",
        )
        .unwrap();
        // Every agent without a team in config.toml; an empty cell is left out.
        let d = DIAGNOSTICS.of_run(&dir).unwrap();
        assert_eq!(d[0], vec![(99.0, 4.75), (199.0, 0.25)]);
        assert_eq!(d[1], vec![(99.0, 13.0 / 3.0), (199.0, 2.0)]);
        // Physical deception: `adversaries` is given DDPG, the algorithm trains the good team.
        std::fs::write(dir.join("config.toml"), "adversaries = \"ddpg\"\n").unwrap();
        let d = DIAGNOSTICS.of_run(&dir).unwrap();
        assert_eq!(d[0], vec![(99.0, 0.5), (199.0, 0.25)]);
        assert_eq!(d[1], vec![(99.0, 2.0), (199.0, 2.0)]);
        assert_eq!(d[2], vec![(99.0, 3.0), (199.0, 1.0)]);
        std::fs::write(dir.join("config.toml"), "good = \"ddpg\"\n").unwrap();
        assert_eq!(DIAGNOSTICS.of_run(&dir).unwrap()[2], vec![(99.0, 9.0)]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn seeds_combine_with_a_band() {
        let a = vec![(100.0, 1.0), (200.0, 3.0)];
        let b = vec![(100.0, 3.0)];
        let p = combine_seeds(&[a, b]);
        assert_eq!(p.len(), 2);
        let (x, m, lo, hi) = p[0];
        assert_eq!((x, m), (100.0, 2.0));
        // Sample STD of {1, 3} is √2; half-width 1.96 · √2 / √2.
        assert!((hi - m - Z95).abs() < 1e-12 && (m - lo - Z95).abs() < 1e-12);
        assert_eq!(p[1], (200.0, 3.0, 3.0, 3.0));
    }

    #[test]
    fn normalisation_spans_zero_to_one() {
        let mut curves = vec![
            Curve {
                label: "a".into(),
                points: vec![(1.0, -2.0, -2.0, -2.0), (2.0, 0.0, 0.0, 0.0)],
            },
            Curve {
                label: "b".into(),
                points: vec![(1.0, 2.0, 2.0, 2.0)],
            },
        ];
        normalise(&mut curves);
        assert_eq!(curves[0].points[0].1, 0.0);
        assert_eq!(curves[0].points[1].1, 0.5);
        assert_eq!(curves[1].points[0].1, 1.0);
    }
}
