//! The trajectory twin's differences over time (`millsim crosscheck --trajectory --plot`):
//! `log10 |dq|` and `log10 |dq'|` of the free-running twin against MuJoCo with their bounds,
//! and the one-step relative acceleration disagreement with its bound.

use super::plot_common::{draw_title_and_notes, render, DrawResult, Figure};
use super::ReportError;
use crate::crosscheck::twin::TwinReport;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Values below this are drawn at it (an exactly zero difference has no logarithm).
const FLOOR: f64 = 1e-18;

struct TwinFigure<'a> {
    report: &'a TwinReport,
}

impl Figure for TwinFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let r = self.report;
        root.fill(&WHITE)?;
        let notes = vec![
            format!(
                "{} steps of {} s, MuJoCo {}; {}",
                r.steps, r.dt_s, r.mujoco_version, r.drive
            ),
            format!(
                "after {} steps: |dq| = {:.2e}, |dq'| = {:.2e}; worst one-step {:.2e} (bound up \
                 to {:.2e})",
                r.steps, r.q_diff_max, r.qd_diff_max, r.one_step_rel_max, r.one_step_rel_bound_max
            ),
        ];
        let body = draw_title_and_notes(
            root,
            &format!("Trajectory twin: {} against MuJoCo", r.robot),
            &notes,
        )?;
        let t_max = r.series.last().map_or(1.0, |p| p.time_s).max(1e-9);
        // A point's difference and bound in a panel; none once the free twin has stopped.
        type Pick = fn(&crate::crosscheck::twin::TwinPoint) -> Option<(f64, f64)>;
        let panels: [(&str, &str, Pick); 3] = [
            ("free running |dq| and its bound", "log10 |dq| [rad]", |p| {
                p.free.as_ref().map(|f| (f.q_diff, f.q_bound))
            }),
            (
                "free running |dq'| and its bound",
                "log10 |dq'| [rad/s]",
                |p| p.free.as_ref().map(|f| (f.qd_diff, f.qd_bound)),
            ),
            (
                "one step: relative q'' disagreement and its bound",
                "log10 rel",
                |p| Some((p.one_step_rel, p.one_step_rel_bound)),
            ),
        ];
        let log = |v: f64| v.max(FLOOR).log10();
        for (area, (caption, y_label, pick)) in body.split_evenly((3, 1)).iter().zip(panels) {
            let values: Vec<f64> = r
                .series
                .iter()
                .filter_map(pick)
                .flat_map(|(d, b)| [d, b])
                .map(log)
                .collect();
            let lo = values.iter().copied().fold(f64::INFINITY, f64::min).floor() - 0.5;
            let hi = values
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max)
                .ceil()
                + 0.5;
            let (lo, hi) = if lo < hi { (lo, hi) } else { (-18.0, 0.0) };
            let mut chart = ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 20))
                .margin_left(10)
                .margin_right(25)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..t_max, lo..hi)?;
            chart
                .configure_mesh()
                .x_desc("time [s]")
                .y_desc(y_label)
                .axis_desc_style(("sans-serif", 16))
                .label_style(("sans-serif", 14))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            let difference = r
                .series
                .iter()
                .filter_map(|p| pick(p).map(|(d, _)| (p.time_s, log(d))));
            chart
                .draw_series(LineSeries::new(difference, BLUE.stroke_width(2)))?
                .label("difference")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLUE.stroke_width(3)));
            let bound: Vec<(f64, f64)> = r
                .series
                .iter()
                .filter_map(|p| pick(p).map(|(_, b)| (p.time_s, log(b))))
                .collect();
            chart
                .draw_series(DashedLineSeries::new(bound, 8, 5, RED.stroke_width(2)))?
                .label("bound")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], RED.stroke_width(3)));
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
}

/// Writes the twin's plot to `path` (`.png` or `.svg`).
pub fn plot_twin(report: &TwinReport, path: &Path) -> Result<(), ReportError> {
    render(path, (1200, 1100), &TwinFigure { report })
}
