//! Fig. 7's counterpart for vibration: the tool tip's deviation from the path across the tool
//! (feed x and normal y, µm) against time, over its amplitude spectrum with the
//! tooth-passing harmonics and the chatter peak marked.

use super::plot_common::{draw_title_and_notes, padded_range, render, tick_formatter};
use super::plot_common::{DrawResult, Figure};
use super::ReportError;
use crate::vibration::{ChatterMetrics, VibrationRecord};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Points drawn per time trace at most (the record is decimated by taking every k-th step).
const TRACE_POINTS: usize = 4000;
const SIZE: (u32, u32) = (1200, 900);
const FEED: RGBColor = RGBColor(31, 119, 180);
const NORMAL: RGBColor = RGBColor(214, 39, 40);
const HARMONIC: RGBColor = RGBColor(170, 170, 170);

pub struct VibrationFigure<'a> {
    pub title: String,
    pub record: &'a VibrationRecord,
    pub metrics: &'a ChatterMetrics,
    /// The spectrum's upper frequency, Hz.
    pub max_frequency_hz: f64,
}

/// Writes the figure to `path` (`.png` or `.svg`).
pub fn plot_vibration(path: &Path, figure: &VibrationFigure) -> Result<(), ReportError> {
    render(path, SIZE, figure)
}

impl Figure for VibrationFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        draw(root, self)
    }
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &VibrationFigure) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let m = f.metrics;
    let verdict = if m.chatter { "chatter" } else { "no chatter" };
    let mut notes = vec![format!(
        "{verdict}: growth per tooth {}, chatter peak {} at {:.4} mm, forced vibration {:.4} mm (tooth passing {:.1} Hz)",
        m.growth_per_tooth
            .map_or("-".to_string(), |g| format!("{g:.4}")),
        m.chatter_frequency_hz
            .map_or("-".to_string(), |h| format!("{h:.1} Hz")),
        m.chatter_amplitude_mm,
        m.forced_amplitude_mm,
        m.tooth_passing_hz
    )];
    notes.push(format!(
        "surface at the finishing angle: error {:.4} mm, waviness {:.4} mm",
        m.surface_error_mm, m.surface_waviness_mm
    ));
    let body = draw_title_and_notes(root, &f.title, &notes)?;
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 / 2);
    draw_trace(&top, f.record)?;
    draw_spectrum(&bottom, f)?;
    Ok(())
}

fn draw_trace<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    r: &VibrationRecord,
) -> DrawResult<DB> {
    let every = (r.deviation_m.len() / TRACE_POINTS).max(1);
    let points = || {
        r.deviation_m
            .iter()
            .enumerate()
            .step_by(every)
            .map(|(k, d)| {
                (
                    r.start_s + k as f64 * r.plant_dt_s,
                    [1e6 * d[0], 1e6 * d[1]],
                )
            })
    };
    let (t_lo, t_hi) = padded_range(points().map(|p| p.0), 1e-3, 0.0);
    let (y_lo, y_hi) = padded_range(points().flat_map(|p| p.1), 1e-3, 0.05);
    let mut chart = panel(
        area,
        (t_lo..t_hi, "time [s]"),
        (y_lo..y_hi, "tip deviation [µm]"),
    )?;
    for (component, label, color) in [(0, "feed (x)", FEED), (1, "normal (y)", NORMAL)] {
        chart
            .draw_series(LineSeries::new(
                points().map(|(t, d)| (t, d[component])),
                color.stroke_width(1),
            ))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
    }
    draw_legend(&mut chart)
}

fn draw_spectrum<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    f: &VibrationFigure,
) -> DrawResult<DB> {
    let spectrum = f.record.spectrum();
    let top_bin = ((f.max_frequency_hz / spectrum.resolution_hz.max(1e-12)) as usize)
        .min(spectrum.amplitude_m.len().saturating_sub(1));
    let points: Vec<(f64, f64)> = (1..=top_bin)
        .map(|bin| (spectrum.frequency_hz(bin), 1e6 * spectrum.amplitude_m[bin]))
        .collect();
    let y_hi = points.iter().map(|p| p.1).fold(0.0f64, f64::max).max(1e-6) * 1.1;
    let x_hi = f.max_frequency_hz;
    let mut chart = panel(
        area,
        (0.0..x_hi, "frequency [Hz]"),
        (0.0..y_hi, "amplitude [µm]"),
    )?;
    let tooth = f.metrics.tooth_passing_hz;
    let harmonics = (1..).map(|k| k as f64 * tooth).take_while(|h| *h < x_hi);
    chart
        .draw_series(
            harmonics
                .map(|h| PathElement::new(vec![(h, 0.0), (h, y_hi)], HARMONIC.stroke_width(1))),
        )?
        .label("tooth-passing harmonics")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], HARMONIC.stroke_width(3)));
    chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            BLACK.stroke_width(1),
        ))?
        .label("|X| of the tip deviation")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(3)));
    if let Some(hz) = f.metrics.chatter_frequency_hz.filter(|h| *h < x_hi) {
        let a = 1e3 * f.metrics.chatter_amplitude_mm;
        chart
            .draw_series([Circle::new((hz, a), 5, NORMAL.filled())])?
            .label(format!("largest peak off the harmonics, {hz:.1} Hz"))
            .legend(|(x, y)| Circle::new((x + 12, y), 5, NORMAL.filled()));
    }
    draw_legend(&mut chart)
}

type Panel<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One of the figure's two panels: the chart over `x` and `y` (range, axis label), its mesh
/// drawn.
fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (std::ops::Range<f64>, &str),
    y: (std::ops::Range<f64>, &str),
) -> Result<Panel<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let x_fmt = tick_formatter(x.0.end - x.0.start);
    let y_fmt = tick_formatter(y.0.end - y.0.start);
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0, y.0)?;
    chart
        .configure_mesh()
        .x_desc(x.1)
        .y_desc(y.1)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .axis_desc_style(("sans-serif", 18))
        .label_style(("sans-serif", 15))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()?;
    Ok(chart)
}

/// The panel's legend, upper right.
fn draw_legend<'a, DB: DrawingBackend + 'a>(chart: &mut Panel<'a, DB>) -> DrawResult<DB> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()?;
    Ok(())
}
