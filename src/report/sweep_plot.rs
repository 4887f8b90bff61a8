//! A metric of a sweep against one swept key, one line per controller (the mean over the
//! points that share the key's value: other swept keys and repeats), log scale on the
//! metric when all its values are positive and span more than a decade.

use super::plot_common::{draw_title_and_notes, render, tick_formatter, DrawResult, Figure};
use super::ReportError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One controller's line: (key value, metric) sorted by key value.
pub struct SweepLine {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

pub struct SweepFigure {
    pub title: String,
    pub notes: Vec<String>,
    pub key: String,
    pub metric: String,
    pub lines: Vec<SweepLine>,
}

const SIZE: (u32, u32) = (1100, 750);

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Writes the figure to `path` (`.png` or `.svg`).
pub fn plot_sweep(path: &Path, figure: &SweepFigure) -> Result<(), ReportError> {
    render(path, SIZE, figure)
}

impl Figure for SweepFigure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let body = draw_title_and_notes(root, &self.title, &self.notes)?;
        let all = || self.lines.iter().flat_map(|l| l.points.iter());
        let (x_lo, x_hi) = super::plot_common::padded_range(all().map(|p| p.0), 1e-9, 0.03);
        let ys: Vec<f64> = all().map(|p| p.1).filter(|y| y.is_finite()).collect();
        let (y_min, y_max) = ys
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(*y), b.max(*y))
            });
        let log = y_min > 0.0 && y_max / y_min > 10.0;
        let x_fmt = tick_formatter(x_hi - x_lo);
        if log {
            let mut chart = ChartBuilder::on(&body)
                .margin(20)
                .x_label_area_size(50)
                .y_label_area_size(90)
                .build_cartesian_2d(x_lo..x_hi, (y_min / 1.5..y_max * 1.5).log_scale())?;
            chart
                .configure_mesh()
                .x_desc(&self.key)
                .y_desc(&self.metric)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&|v| format!("{v:.1e}"))
                .label_style(("sans-serif", 16))
                .draw()?;
            self.series(&mut chart)?;
        } else {
            let (y_lo, y_hi) = super::plot_common::padded_range(ys.iter().copied(), 1e-12, 0.05);
            let y_fmt = tick_formatter(y_hi - y_lo);
            let mut chart = ChartBuilder::on(&body)
                .margin(20)
                .x_label_area_size(50)
                .y_label_area_size(90)
                .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
            chart
                .configure_mesh()
                .x_desc(&self.key)
                .y_desc(&self.metric)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&y_fmt)
                .label_style(("sans-serif", 16))
                .draw()?;
            self.series(&mut chart)?;
        }
        Ok(())
    }
}

impl SweepFigure {
    fn series<'a, DB: DrawingBackend + 'a, CT>(
        &self,
        chart: &mut ChartContext<'a, DB, CT>,
    ) -> DrawResult<DB>
    where
        CT: plotters::coord::CoordTranslate<From = (f64, f64)>,
    {
        for (k, line) in self.lines.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let points: Vec<(f64, f64)> = line
                .points
                .iter()
                .copied()
                .filter(|p| p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
                .label(line.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart.draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 4, colour.filled())),
            )?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()?;
        Ok(())
    }
}
