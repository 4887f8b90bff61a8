//! The tool path and its joint reference in one figure: on the left the path of the tool tip
//! on the workpiece's top face (top view of the base frame, mm, equal scales, with the face's
//! outline, the tool's circle at the start and the end, and the direction of travel); on the
//! right q_d(t) of the six joints, one panel each, in degrees.
//!
//! The format follows the file name (`.png` or `.svg`, see [`super::plot_common::PlotFormat`]).

use super::plot_common::{
    draw_title_and_notes, padded_range, render, tick_formatter, DrawResult, Figure,
};
use super::ReportError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// What to draw.
pub struct PathFigure<'a> {
    /// On top, in bold.
    pub title: String,
    /// Lines under the title.
    pub notes: Vec<String>,
    /// Centre (x, y) of the workpiece's top face, mm.
    pub face_center_mm: [f64; 2],
    /// Edge lengths of the face along x and y, mm.
    pub face_size_mm: [f64; 2],
    /// (x, y) of the robot base's origin, mm: an arrow at the face's edge points to it.
    pub base_mm: [f64; 2],
    /// The tool tip along the path, (x, y) mm.
    pub path_mm: &'a [(f64, f64)],
    /// The tool's circle is drawn at the start and the end of the path, mm.
    pub tool_diameter_mm: f64,
    /// Sample times of `joints_deg`, s.
    pub time_s: &'a [f64],
    /// q_d at each sample, deg.
    pub joints_deg: &'a [[f64; 6]],
    /// Panel captions, e.g. "joint1".
    pub joint_labels: [String; 6],
}

/// Width and height of the figure, px.
const SIZE: (u32, u32) = (1700, 960);
const PATH_COLOR: RGBColor = RGBColor(31, 119, 180);
const START_COLOR: RGBColor = RGBColor(44, 160, 44);
const END_COLOR: RGBColor = RGBColor(214, 39, 40);
const FACE_COLOR: RGBColor = RGBColor(120, 120, 120);

/// Writes the figure to `path` (`.png` or `.svg`).
pub fn plot_path(path: &Path, figure: &PathFigure<'_>) -> Result<(), ReportError> {
    render(path, SIZE, figure)
}

impl Figure for PathFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        draw(root, self)
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &PathFigure<'_>,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let body = draw_title_and_notes(root, &figure.title, &figure.notes)?;
    let (body_w, _) = body.dim_in_pixel();
    let (left, right) = body.split_horizontally(body_w * 45 / 100);
    draw_top_view(&left, figure)?;
    draw_joints(&right, figure)
}

/// Points of a circle of radius `r` about `c`, mm.
fn circle(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..=72)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 72.0;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// An arrow from `from` along the unit direction `dir`, `length` and head size in mm.
fn arrow(from: (f64, f64), dir: (f64, f64), length: f64) -> [Vec<(f64, f64)>; 2] {
    let tip = (from.0 + dir.0 * length, from.1 + dir.1 * length);
    let head = 0.3 * length;
    let (c, s) = (0.5f64.cos(), 0.5f64.sin());
    let back = (-dir.0, -dir.1);
    let left = (back.0 * c - back.1 * s, back.0 * s + back.1 * c);
    let right = (back.0 * c + back.1 * s, -back.0 * s + back.1 * c);
    [
        vec![from, tip],
        vec![
            (tip.0 + head * left.0, tip.1 + head * left.1),
            tip,
            (tip.0 + head * right.0, tip.1 + head * right.1),
        ],
    ]
}

fn draw_top_view<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    figure: &PathFigure<'_>,
) -> DrawResult<DB> {
    let caption_height = 34;
    let (caption, plot) = area.split_vertically(caption_height);
    caption.draw(&Text::new(
        "Tool tip on the top face (top view, base frame)",
        (20, 6),
        ("sans-serif", 20).into_font(),
    ))?;
    // Equal scales: the ranges follow the plotting area's aspect ratio.
    let (margin, x_label, y_label) = (15u32, 50u32, 75u32);
    let (w, h) = plot.dim_in_pixel();
    let plot_w = w.saturating_sub(2 * margin + y_label).max(1) as f64;
    let plot_h = h.saturating_sub(2 * margin + x_label).max(1) as f64;
    let [cx, cy] = figure.face_center_mm;
    let [lx, ly] = figure.face_size_mm;
    // The face with a rim of 10% around it, widened along one axis to the area's aspect.
    let (mut half_x, mut half_y) = (0.6 * lx, 0.6 * ly);
    if half_x / half_y < plot_w / plot_h {
        half_x = half_y * plot_w / plot_h;
    } else {
        half_y = half_x * plot_h / plot_w;
    }
    let (x0, x1, y0, y1) = (cx - half_x, cx + half_x, cy - half_y, cy + half_y);
    let mut chart = ChartBuilder::on(&plot)
        .margin(margin)
        .x_label_area_size(x_label)
        .y_label_area_size(y_label)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let x_ticks = tick_formatter(x1 - x0);
    let y_ticks = tick_formatter(y1 - y0);
    chart
        .configure_mesh()
        .x_desc("x [mm]")
        .y_desc("y [mm]")
        .x_label_formatter(&x_ticks)
        .y_label_formatter(&y_ticks)
        .axis_desc_style(("sans-serif", 17))
        .label_style(("sans-serif", 15))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()?;

    // The face's outline and its centre.
    let (fx0, fx1, fy0, fy1) = (cx - lx / 2.0, cx + lx / 2.0, cy - ly / 2.0, cy + ly / 2.0);
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(fx0, fy0), (fx1, fy0), (fx1, fy1), (fx0, fy1), (fx0, fy0)],
            FACE_COLOR.stroke_width(2),
        )))?
        .label("workpiece top face")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], FACE_COLOR.stroke_width(2)));
    let tick = 0.02 * lx.min(ly);
    for segment in [
        vec![(cx - tick, cy), (cx + tick, cy)],
        vec![(cx, cy - tick), (cx, cy + tick)],
    ] {
        chart.draw_series(std::iter::once(PathElement::new(
            segment,
            FACE_COLOR.stroke_width(1),
        )))?;
    }

    // The path.
    chart
        .draw_series(LineSeries::new(
            figure.path_mm.iter().copied(),
            PATH_COLOR.stroke_width(2),
        ))?
        .label("tool tip (tool centre)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], PATH_COLOR.stroke_width(3)));

    let radius = 0.5 * figure.tool_diameter_mm;
    if let (Some(&start), Some(&end)) = (figure.path_mm.first(), figure.path_mm.last()) {
        for (point, color, label) in [(start, START_COLOR, "start"), (end, END_COLOR, "end")] {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    circle(point, radius),
                    color.stroke_width(2),
                )))?
                .label(format!(
                    "tool (D = {} mm) at the {label}",
                    figure.tool_diameter_mm
                ))
                .legend(move |(x, y)| Circle::new((x + 15, y), 6, color.stroke_width(2)));
            chart.draw_series(std::iter::once(Circle::new(point, 4, color.filled())))?;
        }
        // Direction of travel: from the start along the first stretch of the path.
        if let Some(&next) = figure
            .path_mm
            .iter()
            .find(|p| ((p.0 - start.0).powi(2) + (p.1 - start.1).powi(2)).sqrt() > 2.0)
        {
            let (dx, dy) = (next.0 - start.0, next.1 - start.1);
            let n = (dx * dx + dy * dy).sqrt();
            let from = (start.0 + 1.5 * radius, start.1);
            for part in arrow(from, (dx / n, dy / n), 3.0 * radius) {
                chart.draw_series(std::iter::once(PathElement::new(
                    part,
                    START_COLOR.stroke_width(3),
                )))?;
            }
            chart.draw_series(std::iter::once(Text::new(
                "feed",
                (from.0 + 0.8 * radius, from.1 - 1.5 * radius),
                ("sans-serif", 15).into_font().color(&START_COLOR),
            )))?;
        }
    }

    // Where the robot is: an arrow at the face's edge toward the base origin.
    let [bx, by] = figure.base_mm;
    let (dx, dy) = (bx - cx, by - cy);
    let n = (dx * dx + dy * dy).sqrt();
    if n > 0.0 {
        let dir = (dx / n, dy / n);
        let reach = 0.5 * lx.min(ly) + 0.02 * lx;
        let from = (cx + dir.0 * reach, cy + dir.1 * reach);
        for part in arrow(from, dir, 0.06 * lx) {
            chart.draw_series(std::iter::once(PathElement::new(
                part,
                BLACK.mix(0.6).stroke_width(2),
            )))?;
        }
        chart.draw_series(std::iter::once(Text::new(
            format!("robot base ({bx:.0}, {by:.0}) mm"),
            (from.0 - 0.04 * lx, from.1 - 0.04 * ly),
            ("sans-serif", 14).into_font().color(&BLACK.mix(0.7)),
        )))?;
    }

    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 15))
        .draw()?;
    Ok(())
}

fn draw_joints<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    figure: &PathFigure<'_>,
) -> DrawResult<DB> {
    let caption_height = 34;
    let (caption, panels) = area.split_vertically(caption_height);
    caption.draw(&Text::new(
        "Joint reference q_d(t) from the inverse kinematics",
        (20, 6),
        ("sans-serif", 20).into_font(),
    ))?;
    let (t0, t1) = match (figure.time_s.first(), figure.time_s.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        _ => (0.0, 1.0),
    };
    let areas = panels.split_evenly((3, 2));
    for (j, panel) in areas.iter().enumerate() {
        let values = || figure.joints_deg.iter().map(move |q| q[j]);
        // At least 0.1 deg of span, so a nearly constant joint is not drawn as noise.
        let (lo, hi) = padded_range(values(), 0.1, 0.08);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{}: q_d [deg]", figure.joint_labels[j]),
                ("sans-serif", 17),
            )
            .margin_left(8)
            .margin_right(20)
            .margin_bottom(4)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        let x_ticks = tick_formatter(t1 - t0);
        let y_ticks = tick_formatter(hi - lo);
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(format!("q{} [deg]", j + 1))
            .x_label_formatter(&x_ticks)
            .y_label_formatter(&y_ticks)
            .x_labels(6)
            .y_labels(6)
            .axis_desc_style(("sans-serif", 15))
            .label_style(("sans-serif", 13))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        chart.draw_series(LineSeries::new(
            figure.time_s.iter().copied().zip(values()),
            PATH_COLOR.stroke_width(2),
        ))?;
    }
    Ok(())
}
