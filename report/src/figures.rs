//! The paper's figures as PNG files, drawn with plotters into a bitmap. Text uses the DejaVu Sans
//! font embedded in this crate (`fonts/`, Bitstream Vera licence), so no system font is needed.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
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
}
