//! The cutting load on the tool over time, one panel per component (Fx, Fy, Fz, Mz), every
//! case in each panel: the counterpart of Fig. 6 of the seed paper.
//!
//! The format follows the file name: `.png` (raster; text drawn with DejaVu Sans from the
//! `dejavu` crate, so no system font is needed) or `.svg`.

use super::plot_common::{draw_title_and_notes, render, tick_formatter, DrawResult, Figure};
use super::ReportError;
use crate::cutting::CuttingLoad;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One curve per case.
pub struct ForceSeries<'a> {
    /// Legend text, e.g. "case 1 (Ktc = 1844.4 N/mm^2)".
    pub label: String,
    /// Sample times, s.
    pub time: &'a [f64],
    /// The load at each sample (same length as `time`).
    pub loads: &'a [CuttingLoad],
}

/// Width and height of the figure, px.
const SIZE: (u32, u32) = (1200, 1400);

/// Colours and dash of case i (cycled): distinguishable in colour and in grey.
const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// What to draw.
pub struct ForcesFigure<'a> {
    /// On top, in bold.
    pub title: String,
    /// Lines under the title (process parameters, frame).
    pub notes: Vec<String>,
    /// Draws a thin vertical line at every multiple of this time, s, labelled with the
    /// revolution that starts there.
    pub revolution_period: Option<f64>,
    pub series: Vec<ForceSeries<'a>>,
}

/// Writes the figure to `path` (`.png` or `.svg`).
pub fn plot_forces(path: &Path, figure: &ForcesFigure<'_>) -> Result<(), ReportError> {
    render(path, SIZE, figure)
}

impl Figure for ForcesFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        draw(root, self)
    }
}

/// The four panels: (caption, y-axis label, value of a load).
type Panel = (&'static str, &'static str, fn(&CuttingLoad) -> f64);

const PANELS: [Panel; 4] = [
    ("Fx: feed force on the tool", "Fx [N]", |l| l.fx),
    ("Fy: normal force on the tool", "Fy [N]", |l| l.fy),
    (
        "Fz: axial force on the tool (+ toward the spindle)",
        "Fz [N]",
        |l| l.fz,
    ),
    ("Mz: torque on the tool about its axis", "Mz [N·m]", |l| {
        l.mz
    }),
];

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &ForcesFigure<'_>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let series = &figure.series;
    root.fill(&WHITE)?;
    let body = draw_title_and_notes(root, &figure.title, &figure.notes)?;

    let (t_min, t_max) = series
        .iter()
        .flat_map(|s| s.time.iter().copied())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
    let (t_min, t_max) = if t_min < t_max {
        (t_min * 1e3, t_max * 1e3)
    } else {
        (0.0, 1.0)
    };

    let areas = body.split_evenly((PANELS.len(), 1));
    for (area, (caption, y_label, value)) in areas.iter().zip(PANELS) {
        let (lo, hi) = series
            .iter()
            .flat_map(|s| s.loads.iter().map(value))
            .fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        // Room above the curves for the legend; zero is always on the axis.
        let span = (hi - lo).max(1e-9);
        let (y_lo, y_hi) = (lo - 0.05 * span, hi + 0.35 * span);

        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 20))
            .margin_left(10)
            .margin_right(25)
            .margin_bottom(5)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(t_min..t_max, y_lo..y_hi)?;
        let x_ticks = tick_formatter(t_max - t_min);
        let y_ticks = tick_formatter(y_hi - y_lo);
        chart
            .configure_mesh()
            .x_desc("time [ms]")
            .y_desc(y_label)
            .x_label_formatter(&x_ticks)
            .y_label_formatter(&y_ticks)
            .axis_desc_style(("sans-serif", 17))
            .label_style(("sans-serif", 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;

        if let Some(period) = figure.revolution_period.filter(|p| *p > 0.0) {
            let period_ms = period * 1e3;
            let mut revolution = 1;
            while (revolution as f64) * period_ms < t_max {
                let t = revolution as f64 * period_ms;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(t, y_lo), (t, y_hi)],
                    BLACK.mix(0.5).stroke_width(1),
                )))?;
                chart.draw_series(std::iter::once(Text::new(
                    format!("revolution {}", revolution + 1),
                    (t + 0.004 * (t_max - t_min), y_hi - 0.03 * (y_hi - y_lo)),
                    ("sans-serif", 14).into_font().color(&BLACK.mix(0.6)),
                )))?;
                revolution += 1;
            }
        }

        for (index, s) in series.iter().enumerate() {
            let color = PALETTE[index % PALETTE.len()];
            let style = color.stroke_width(2);
            let points = s.time.iter().zip(s.loads).map(|(t, l)| (t * 1e3, value(l)));
            let legend = move |(x, y): (i32, i32)| {
                PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(3))
            };
            if index % 2 == 0 {
                chart
                    .draw_series(LineSeries::new(points, style))?
                    .label(&s.label)
                    .legend(legend);
            } else {
                // Dashed, so that overlapping curves stay apart in print and in grey.
                chart
                    .draw_series(DashedLineSeries::new(points, 8, 5, style))?
                    .label(&s.label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 12, y)], color.stroke_width(3))
                    });
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 15))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::plot_common::PlotFormat;

    #[test]
    fn format_from_extension() {
        assert_eq!(
            PlotFormat::from_path(Path::new("a.png")).unwrap(),
            PlotFormat::Png
        );
        assert_eq!(
            PlotFormat::from_path(Path::new("a.SVG")).unwrap(),
            PlotFormat::Svg
        );
        assert!(PlotFormat::from_path(Path::new("a.pdf")).is_err());
        assert!(PlotFormat::from_path(Path::new("a")).is_err());
    }
}
