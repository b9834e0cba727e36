//! The paper's figures as PNG files, drawn with plotters into a bitmap. Text uses the DejaVu Sans
//! font embedded in this crate (`fonts/`, Bitstream Vera licence), so no system font is needed.

use std::ops::Range;
use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::records::{EpochLoss, Segment, TickRow};
use crate::stats;

/// The embedded font (DejaVu Sans, see `fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Robot colours: robot 1 red, robot 2 blue (the paper's), then others.
const ROBOT_COLORS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];
const TRAIN_COLOR: RGBColor = RGBColor(31, 119, 180);
const VAL_COLOR: RGBColor = RGBColor(255, 127, 14);
const BAR_COLOR: RGBColor = RGBColor(120, 120, 120);

/// Colour of robot `k`.
pub fn robot_color(k: usize) -> RGBColor {
    ROBOT_COLORS[k % ROBOT_COLORS.len()]
}

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
            .map_err(|_| anyhow!("the embedded font is not a valid TrueType font"));
    });
    result
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e:?}")
}

/// `x` as an integer if it is one, else nothing (axis labels of counts).
fn integer_label(x: f64) -> String {
    if (x - x.round()).abs() < 1e-6 {
        format!("{:.0}", x.round())
    } else {
        String::new()
    }
}

/// Keeps at most `max` evenly spaced points (the last one included).
fn decimate<T: Copy>(points: &[T], max: usize) -> Vec<T> {
    if points.len() <= max || max < 2 {
        return points.to_vec();
    }
    let step = points.len().div_ceil(max);
    let mut out: Vec<T> = points.iter().step_by(step).copied().collect();
    if !(points.len() - 1).is_multiple_of(step) {
        out.push(points[points.len() - 1]);
    }
    out
}

fn padded_range(lo: f64, hi: f64, floor: f64, ceil: f64) -> (f64, f64) {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (floor, ceil)
    };
    let pad = ((hi - lo) * 0.08).max(0.02);
    ((lo - pad).max(floor), (hi + pad).min(ceil))
}

/// Figure 5: each robot's reward as a rolling mean of `window` over the run (left axis), and the
/// collisions (R1 + R2) of each segment as bars (right axis).
pub fn reward_figure(
    path: &Path,
    title: &str,
    rewards: &[crate::records::RewardSeries],
    segments: &[Segment],
    window: usize,
) -> Result<()> {
    register_font()?;
    let rolled: Vec<Vec<(f64, f64)>> = rewards
        .iter()
        .map(|r| {
            let values: Vec<f64> = r.iter().map(|(_, v)| *v).collect();
            let means = stats::rolling_mean(&values, window);
            let points: Vec<(f64, f64)> = r
                .iter()
                .zip(means)
                .map(|((t, _), m)| (*t as f64, m))
                .collect();
            decimate(&points, 3000)
        })
        .collect();
    let last_tick = rewards
        .iter()
        .filter_map(|r| r.last().map(|(t, _)| *t + 1))
        .chain(segments.iter().map(|s| s.end_tick))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let (lo, hi) = rolled
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, y)| {
            (lo.min(*y), hi.max(*y))
        });
    let (lo, hi) = padded_range(lo, hi, -1.05, 1.05);
    let max_collisions = segments.iter().map(|s| s.collisions).max().unwrap_or(0) as f64;
    let bar_top = (max_collisions * 1.15).max(1.0);

    let root = BitMapBackend::new(path, (1100, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .right_y_label_area_size(65)
        .build_cartesian_2d(0f64..last_tick, lo..hi)
        .map_err(err)?
        .set_secondary_coord(0f64..last_tick, 0f64..bar_top);
    chart
        .configure_mesh()
        .x_desc("tick")
        .y_desc(format!("reward (rolling mean of {window})"))
        .x_label_formatter(&|x| crate::analysis::tick_label(*x as u64))
        .y_label_formatter(&|y| format!("{:.2}", if y.abs() < 5e-3 { 0.0 } else { *y }))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    chart
        .configure_secondary_axes()
        .y_desc("collisions per segment (R1+R2)")
        .y_label_formatter(&|y| integer_label(*y))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .draw()
        .map_err(err)?;
    chart
        .draw_secondary_series(segments.iter().map(|s| {
            let w = (s.end_tick - s.start_tick) as f64;
            let (x0, x1) = (s.start_tick as f64 + 0.06 * w, s.end_tick as f64 - 0.06 * w);
            Rectangle::new(
                [(x0, 0.0), (x1, s.collisions as f64)],
                BAR_COLOR.mix(0.35).filled(),
            )
        }))
        .map_err(err)?
        .label("collisions per segment")
        .legend(|(x, y)| {
            Rectangle::new([(x, y - 6), (x + 18, y + 6)], BAR_COLOR.mix(0.35).filled())
        });
    chart
        .draw_secondary_series(segments.iter().map(|s| {
            Text::new(
                s.collisions.to_string(),
                (
                    (s.start_tick + s.end_tick) as f64 / 2.0,
                    s.collisions as f64,
                ),
                (FAMILY, 13)
                    .into_font()
                    .color(&BLACK)
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Bottom,
                    )),
            )
        }))
        .map_err(err)?;
    let width = if rolled.iter().any(|p| p.len() > 1500) {
        1
    } else {
        2
    };
    for (k, points) in rolled.iter().enumerate() {
        let color = robot_color(k);
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(width),
            ))
            .map_err(err)?
            .label(format!("robot {}", k + 1))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// One panel of the trajectory figure.
pub struct TrajectoryPanel {
    /// Panel title.
    pub title: String,
    /// Per robot, the points to draw in order.
    pub robots: Vec<Vec<TickRow>>,
}

/// Figure 7: each robot's last points, drawn inside the arena square, one panel per test.
pub fn trajectories_figure(path: &Path, panels: &[TrajectoryPanel], side_m: f64) -> Result<()> {
    register_font()?;
    let cols = panels.len().clamp(1, 2);
    let rows = panels.len().div_ceil(cols).max(1);
    let cell = 520u32;
    let root =
        BitMapBackend::new(path, (cell * cols as u32, cell * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((rows, cols));
    let pad = side_m * 0.03;
    for (panel, area) in panels.iter().zip(areas) {
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, (FAMILY, 18))
            .margin(10)
            .x_label_area_size(38)
            .y_label_area_size(48)
            .build_cartesian_2d(-pad..side_m + pad, -pad..side_m + pad)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .x_labels(6)
            .y_labels(6)
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, 0.0), (side_m, side_m)],
                BLACK.stroke_width(2),
            )))
            .map_err(err)?;
        for (k, rows) in panel.robots.iter().enumerate() {
            let color = robot_color(k);
            chart
                .draw_series(LineSeries::new(
                    rows.iter().map(|r| (r.x_m, r.y_m)),
                    color.mix(0.75).stroke_width(1),
                ))
                .map_err(err)?
                .label(format!("robot {}", k + 1))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                });
            if let Some(last) = rows.last() {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (last.x_m, last.y_m),
                        5,
                        color.filled(),
                    )))
                    .map_err(err)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FAMILY, 13))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Figure 6: training (blue) and validation (orange) loss per epoch, one panel per robot.
pub fn loss_figure(path: &Path, title: &str, robots: &[Vec<EpochLoss>]) -> Result<()> {
    register_font()?;
    let cols = robots.len().max(1);
    let root = BitMapBackend::new(path, (560 * cols as u32, 460)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FAMILY, 20)).map_err(err)?;
    let areas = root.split_evenly((1, cols));
    for (k, (losses, area)) in robots.iter().zip(areas).enumerate() {
        let epochs = losses.iter().map(|l| l.epoch).max().unwrap_or(1).max(1) as f64;
        let top = losses
            .iter()
            .flat_map(|l| [Some(l.train_loss), l.val_loss])
            .flatten()
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        let top = if top > 0.0 { top * 1.08 } else { 1.0 };
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("robot {}", k + 1), (FAMILY, 17))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(62)
            .build_cartesian_2d(0.5f64..epochs + 0.5, 0f64..top)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("epoch")
            .y_desc("loss (MSE, standardised)")
            .x_labels((epochs as usize).min(12))
            .x_label_formatter(&|x| integer_label(*x))
            .y_label_formatter(&|y| format!("{y:.3}"))
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()
            .map_err(err)?;
        let series = [
            (
                "training loss",
                TRAIN_COLOR,
                losses
                    .iter()
                    .map(|l| (l.epoch as f64, l.train_loss))
                    .collect::<Vec<_>>(),
            ),
            (
                "validation loss",
                VAL_COLOR,
                losses
                    .iter()
                    .filter_map(|l| Some((l.epoch as f64, l.val_loss?)))
                    .collect(),
            ),
        ];
        for (label, color, points) in series {
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(err)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                });
            chart
                .draw_series(points.iter().map(|p| Circle::new(*p, 3, color.filled())))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FAMILY, 13))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// One point of a [`DoseSeries`]: the mean over seeds at one setting `x`.
#[derive(Clone, Debug, PartialEq)]
pub struct DosePoint {
    /// The setting (the "dose"), e.g. a noise level or a number of robots.
    pub x: f64,
    /// Mean of the response at `x`.
    pub mean: f64,
    /// Half-width of the 95 % confidence interval of the mean (drawn as an error bar), if any.
    pub ci95: Option<f64>,
}

/// One line of the dose–response figure.
#[derive(Clone, Debug, PartialEq)]
pub struct DoseSeries {
    /// Legend label.
    pub name: String,
    /// The points, in any order (drawn sorted by `x`).
    pub points: Vec<DosePoint>,
}

/// Whether the dose axis is logarithmic: every `x` positive and max/min ≥ 10.
fn dose_axis_is_log(xs: &[f64]) -> bool {
    let (lo, hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(*x), hi.max(*x))
        });
    !xs.is_empty() && lo > 0.0 && hi / lo >= 10.0
}

/// A short axis label of a number: an integer as one, else up to 3 significant digits.
fn number_label(x: f64) -> String {
    if x == 0.0 || (x.abs() >= 1.0 && (x - x.round()).abs() < 1e-9 * x.abs().max(1.0)) {
        return format!("{:.0}", x.round());
    }
    let digits = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A dose–response figure: each series as a line with markers through its means against `x`,
/// with vertical error bars of ± the 95 % confidence half-width where one is given. The x axis
/// is logarithmic (base 10) if every x is positive and max/min ≥ 10, linear otherwise. If
/// `baseline` is given it is drawn as a thin dashed horizontal line labelled "baseline". The
/// legend is at the upper right, above the data (the y range leaves room for it).
/// Points with a non-finite x or mean are left out; a non-finite CI draws no bar.
pub fn dose_response_figure(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[DoseSeries],
    baseline: Option<f64>,
) -> Result<()> {
    register_font()?;
    let cleaned: Vec<(String, Vec<DosePoint>)> = series
        .iter()
        .map(|s| {
            let mut points: Vec<DosePoint> = s
                .points
                .iter()
                .filter(|p| p.x.is_finite() && p.mean.is_finite())
                .map(|p| DosePoint {
                    ci95: p.ci95.filter(|c| c.is_finite()).map(f64::abs),
                    ..p.clone()
                })
                .collect();
            points.sort_by(|a, b| a.x.total_cmp(&b.x));
            (s.name.clone(), points)
        })
        .collect();
    let xs: Vec<f64> = cleaned
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.x))
        .collect();
    let baseline = baseline.filter(|b| b.is_finite());
    let (y_lo, y_hi) = cleaned
        .iter()
        .flat_map(|(_, p)| p.iter())
        .flat_map(|p| {
            let c = p.ci95.unwrap_or(0.0);
            [p.mean - c, p.mean + c]
        })
        .chain(baseline)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
            (lo.min(y), hi.max(y))
        });
    // Head room above the data for the legend (upper right), one line per entry.
    let entries = cleaned.len() + usize::from(baseline.is_some());
    let y_range = if y_lo.is_finite() {
        let pad = ((y_hi - y_lo) * 0.08)
            .max(y_hi.abs().max(y_lo.abs()) * 0.05)
            .max(1e-3);
        let legend = (y_hi - y_lo + 2.0 * pad) * 0.07 * entries as f64;
        (y_lo - pad)..(y_hi + pad + legend)
    } else {
        0.0..1.0
    };
    let (x_lo, x_hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(*x), hi.max(*x))
        });

    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let labels = DoseLabels {
        title,
        x_label,
        y_label,
    };
    if dose_axis_is_log(&xs) {
        let range = (x_lo / 1.25..x_hi * 1.25).log_scale();
        draw_dose(
            &root,
            range,
            x_lo / 1.25..x_hi * 1.25,
            y_range,
            &labels,
            &cleaned,
            baseline,
        )?;
    } else {
        let (x_lo, x_hi) = if x_lo.is_finite() {
            (x_lo, x_hi)
        } else {
            (0.0, 1.0)
        };
        let pad = ((x_hi - x_lo) * 0.05)
            .max(x_hi.abs().max(x_lo.abs()) * 0.05)
            .max(0.5);
        let range = (x_lo - pad)..(x_hi + pad);
        draw_dose(
            &root,
            range.clone(),
            range,
            y_range,
            &labels,
            &cleaned,
            baseline,
        )?;
    }
    root.present().map_err(err)?;
    Ok(())
}

struct DoseLabels<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
}

/// The body of [`dose_response_figure`] for either kind of x axis (`x_spec`, spanning
/// `x_span`).
fn draw_dose<X>(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    x_spec: X,
    x_span: Range<f64>,
    y_range: Range<f64>,
    labels: &DoseLabels<'_>,
    series: &[(String, Vec<DosePoint>)],
    baseline: Option<f64>,
) -> Result<()>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(root)
        .caption(labels.title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x_spec, y_range)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(labels.x_label)
        .y_desc(labels.y_label)
        .x_label_formatter(&|x| number_label(*x))
        .y_label_formatter(&|y| number_label(*y))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    if let Some(b) = baseline {
        let style: ShapeStyle = BLACK.mix(0.6).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(
                [(x_span.start, b), (x_span.end, b)],
                8,
                5,
                style,
            ))
            .map_err(err)?
            .label("baseline")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
    }
    for (k, (name, points)) in series.iter().enumerate() {
        let color = robot_color(k);
        chart
            .draw_series(points.iter().filter_map(|p| {
                let c = p.ci95?;
                Some(ErrorBar::new_vertical(
                    p.x,
                    p.mean - c,
                    p.mean,
                    p.mean + c,
                    color.stroke_width(1),
                    10,
                ))
            }))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|p| (p.x, p.mean)),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
        chart
            .draw_series(
                points
                    .iter()
                    .map(|p| Circle::new((p.x, p.mean), 4, color.filled())),
            )
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// What a point of the trade-off figure is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TradeoffKind {
    /// The baseline the others are compared with (black square).
    Baseline,
    /// A scripted policy (grey triangle).
    Scripted,
    /// An A/A check: the baseline with other draws (hollow black circle).
    AaCheck,
    /// A variant (coloured dot).
    Variant,
}

/// A mean over seeds and the half-width of its 95 % confidence interval (none with one seed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanCi {
    /// Mean.
    pub mean: f64,
    /// Half-width of the 95 % CI.
    pub ci95: Option<f64>,
}

impl MeanCi {
    fn span(&self) -> (f64, f64) {
        let c = self.ci95.filter(|c| c.is_finite()).unwrap_or(0.0).abs();
        (self.mean - c, self.mean + c)
    }
}

/// One variant in the trade-off figure.
#[derive(Clone, Debug, PartialEq)]
pub struct TradeoffPoint {
    /// Its name (drawn beside it).
    pub name: String,
    /// What it is.
    pub kind: TradeoffKind,
    /// Robot-caused collisions in the window (y of both panels).
    pub collisions: MeanCi,
    /// Wall-caused reflex triggers (x of the left panel).
    pub wall: MeanCi,
    /// All reflex triggers (x of the right panel).
    pub reflex: MeanCi,
}

const SCRIPTED_COLOR: RGBColor = RGBColor(110, 110, 110);

/// The x value of a trade-off panel.
type Axis = dyn Fn(&TradeoffPoint) -> MeanCi;

/// The trade-off figure: two panels side by side, window collisions (y) against wall triggers
/// (left) and against all reflex triggers (right), every point with its 95 % CI as error bars
/// on both axes and its name beside it. The baseline is a black square, scripted policies grey
/// triangles, A/A checks hollow black circles, the variants dots in the robot colours in turn.
/// Points with a non-finite mean are left out.
pub fn tradeoff_figure(path: &Path, title: &str, points: &[TradeoffPoint]) -> Result<()> {
    register_font()?;
    let points: Vec<&TradeoffPoint> = points
        .iter()
        .filter(|p| {
            [p.collisions.mean, p.wall.mean, p.reflex.mean]
                .iter()
                .all(|v| v.is_finite())
        })
        .collect();
    let root = BitMapBackend::new(path, (1400, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FAMILY, 20)).map_err(err)?;
    let areas = root.split_evenly((1, 2));
    let range = |f: &dyn Fn(&TradeoffPoint) -> MeanCi| {
        let (lo, hi) = points
            .iter()
            .map(|p| f(p).span())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (l, h)| {
                (a.min(l), b.max(h))
            });
        if !lo.is_finite() {
            return 0.0..1.0;
        }
        let pad = ((hi - lo) * 0.1)
            .max(hi.abs().max(lo.abs()) * 0.05)
            .max(0.5);
        (lo - pad).max(0.0)..hi + pad
    };
    let y_range = range(&|p| p.collisions);
    let panels: [(&str, &Axis); 2] = [
        ("wall-caused reflex triggers, whole run", &|p| p.wall),
        ("all reflex triggers (robot + wall), whole run", &|p| {
            p.reflex
        }),
    ];
    for ((x_desc, x_of), area) in panels.into_iter().zip(areas) {
        let mut chart = ChartBuilder::on(&area)
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(range(x_of), y_range.clone())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("robot-caused collisions, window")
            .x_label_formatter(&|x| number_label(*x))
            .y_label_formatter(&|y| number_label(*y))
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        let mut variant = 0;
        for p in &points {
            let (x, y) = (x_of(p), p.collisions);
            let color = match p.kind {
                TradeoffKind::Baseline | TradeoffKind::AaCheck => BLACK,
                TradeoffKind::Scripted => SCRIPTED_COLOR,
                TradeoffKind::Variant => {
                    variant += 1;
                    robot_color(variant - 1)
                }
            };
            let bar = color.mix(0.8).stroke_width(1);
            let ((x_lo, x_hi), (y_lo, y_hi)) = (x.span(), y.span());
            chart
                .draw_series(std::iter::once(ErrorBar::new_vertical(
                    x.mean, y_lo, y.mean, y_hi, bar, 8,
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(ErrorBar::new_horizontal(
                    y.mean, x_lo, x.mean, x_hi, bar, 8,
                )))
                .map_err(err)?;
            let at = (x.mean, y.mean);
            match p.kind {
                TradeoffKind::Baseline => {
                    chart
                        .draw_series(std::iter::once(
                            EmptyElement::at(at)
                                + Rectangle::new([(-6, -6), (6, 6)], color.filled()),
                        ))
                        .map_err(err)?;
                }
                TradeoffKind::Scripted => {
                    chart
                        .draw_series(std::iter::once(TriangleMarker::new(at, 8, color.filled())))
                        .map_err(err)?;
                }
                TradeoffKind::AaCheck => {
                    chart
                        .draw_series(std::iter::once(Circle::new(at, 6, color.stroke_width(2))))
                        .map_err(err)?;
                }
                TradeoffKind::Variant => {
                    chart
                        .draw_series(std::iter::once(Circle::new(at, 5, color.filled())))
                        .map_err(err)?;
                }
            }
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at(at)
                        + Text::new(p.name.clone(), (7, -16), (FAMILY, 13).into_font()),
                ))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimate_keeps_ends() {
        let v: Vec<u32> = (0..10).collect();
        assert_eq!(decimate(&v, 20), v);
        let d = decimate(&v, 4);
        assert_eq!(d.first(), Some(&0));
        assert_eq!(d.last(), Some(&9));
        assert!(d.len() <= 5);
    }

    #[test]
    fn dose_axis_and_labels() {
        assert!(dose_axis_is_log(&[0.01, 0.1, 0.05]));
        assert!(!dose_axis_is_log(&[1.0, 9.0]));
        assert!(!dose_axis_is_log(&[0.0, 10.0, 100.0]));
        assert!(!dose_axis_is_log(&[-1.0, 10.0]));
        assert!(!dose_axis_is_log(&[]));
        assert_eq!(number_label(20.0), "20");
        assert_eq!(number_label(0.0), "0");
        assert_eq!(number_label(0.05), "0.05");
        assert_eq!(number_label(2.5), "2.5");
        assert_eq!(number_label(0.123456), "0.123");
        assert_eq!(number_label(-1.25), "-1.25");
    }

    /// Decodes a PNG into (width, height, RGB pixels).
    fn decode_png(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        let channels = info.color_type.samples();
        assert!(channels >= 3);
        let pixels = buf[..info.buffer_size()]
            .chunks(channels)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        (info.width, info.height, pixels)
    }

    #[test]
    fn dose_response_figure_writes_png() {
        let dir = std::env::temp_dir().join(format!("arena-report-dose-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let point = |x: f64, mean: f64, ci95: Option<f64>| DosePoint { x, mean, ci95 };
        let series = vec![
            DoseSeries {
                name: "LSTM".into(),
                points: vec![
                    point(0.1, 80.0, Some(12.0)),
                    point(0.01, 60.0, Some(9.0)),
                    point(1.0, 150.0, None),
                ],
            },
            DoseSeries {
                name: "no LSTM".into(),
                points: vec![point(0.01, 90.0, Some(20.0)), point(1.0, f64::NAN, None)],
            },
        ];
        let red = robot_color(0);
        let blue = robot_color(1);
        // Log axis (0.01 .. 1), linear axis (1 .. 4), and degenerate inputs.
        let linear = vec![DoseSeries {
            name: "robots".into(),
            points: vec![point(1.0, 0.4, Some(0.1)), point(4.0, 0.7, Some(0.05))],
        }];
        let single = vec![DoseSeries {
            name: "one".into(),
            points: vec![point(3.0, 5.0, None)],
        }];
        let cases: [(&str, &[DoseSeries], Option<f64>); 4] = [
            ("log", &series, Some(100.0)),
            ("linear", &linear, None),
            ("single", &single, Some(5.0)),
            ("empty", &[], None),
        ];
        for (name, s, baseline) in cases {
            let path = dir.join(format!("{name}.png"));
            dose_response_figure(
                &path,
                "collisions vs noise",
                "noise σ",
                "collisions",
                s,
                baseline,
            )
            .unwrap();
            let (w, h, pixels) = decode_png(&path);
            assert_eq!((w, h), (900, 560));
            let count = |c: RGBColor| pixels.iter().filter(|p| **p == [c.0, c.1, c.2]).count();
            assert!(count(WHITE) > pixels.len() / 2, "{name}: mostly white");
            if !s.is_empty() {
                assert!(count(red) > 100, "{name}: the first series is drawn");
            }
            if name == "log" {
                assert!(count(blue) > 50, "the second series is drawn");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tradeoff_figure_writes_png() {
        let dir =
            std::env::temp_dir().join(format!("arena-report-tradeoff-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let v = |mean: f64, ci: Option<f64>| MeanCi { mean, ci95: ci };
        let point = |name: &str, kind, c: f64, wall: f64| TradeoffPoint {
            name: name.into(),
            kind,
            collisions: v(c, Some(c * 0.1)),
            wall: v(wall, Some(20.0)),
            reflex: v(c + wall, None),
        };
        let points = vec![
            point("baseline", TradeoffKind::Baseline, 350.0, 2440.0),
            point("sqe_k1", TradeoffKind::Variant, 281.0, 2628.0),
            point("sqe_k10", TradeoffKind::Variant, 205.0, 4167.0),
            point("avoid", TradeoffKind::Scripted, 90.0, 800.0),
            point("aa", TradeoffKind::AaCheck, 340.0, 2450.0),
            point("broken", TradeoffKind::Variant, f64::NAN, 1.0),
        ];
        let path = dir.join("tradeoff.png");
        tradeoff_figure(&path, "trade-off", &points).unwrap();
        let (w, h, pixels) = decode_png(&path);
        assert_eq!((w, h), (1400, 620));
        let count = |c: RGBColor| pixels.iter().filter(|p| **p == [c.0, c.1, c.2]).count();
        assert!(count(WHITE) > pixels.len() / 2);
        // The first two variants in the robot colours, the scripted one in grey, the baseline
        // and the A/A check in black.
        assert!(count(robot_color(0)) > 50 && count(robot_color(1)) > 50);
        assert!(count(SCRIPTED_COLOR) > 50);
        assert!(count(BLACK) > 100);
        // Nothing to draw is still a figure.
        tradeoff_figure(&dir.join("empty.png"), "empty", &[]).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
