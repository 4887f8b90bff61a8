//! The joint errors e_i(t) = q_d,i(t) - q_i(t) of one or more controllers over a run, one row
//! per joint, every controller in each panel: the counterpart of Fig. 7 of the seed paper.
//!
//! # Axes
//!
//! The errors span three decades: about 2 mrad at t = 0 (the initial offset), about 1 µrad in
//! steady state; and the transient takes 0.1 s of a 5 s run. On one linear axis the whole run
//! is a spike at the left edge and a flat line, and the comparison the figure exists for (how
//! far each controller stays from the reference while it cuts) is invisible. So each joint gets
//! a row of two panels, a broken time axis:
//!
//! - left, "convergence": from the start to twice `transient_s`, the y range from all the data
//!   there (typically mrad), with `transient_s` as a dashed vertical marker;
//! - right, "after the transient": from `transient_s` to the end, the y range from the data
//!   after the transient only (typically µrad), so the transient never squashes it and nothing
//!   needs clipping.
//!
//! Both axes are linear rather than symlog: a reader compares offsets and amplitudes between
//! controllers (is IDPD-HC's offset smaller than IDPD's, by how much?), which a linear axis
//! shows directly, while a symlog's band about zero, where the steady state lives, depends on
//! an arbitrary threshold and folds oscillations about zero. Each panel's unit (rad, mrad,
//! µrad, nrad) is the one in which its largest |e| is at least 1 and below 1000, and zero is
//! always on the y axis, so an offset reads as an offset.
//!
//! Series are told apart by colour and by dash (solid, dashed, dotted, long dashes, cycled),
//! with one legend under the title for all panels. Series of up to about 10k points each draw
//! as they are; the caller decimates longer runs. Non-finite samples are skipped.
//!
//! The format follows the file name (`.png` or `.svg`, see [`super::plot_common::PlotFormat`]).

use super::plot_common::{padded_range, render, tick_formatter, DrawResult, Figure};
use super::ReportError;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;

/// The number of joints drawn: one row each.
pub const JOINTS: usize = 6;

/// One controller's joint errors over time.
pub struct ErrorSeries<'a> {
    /// Legend text, e.g. "IDPD" or "IDPD-HC".
    pub label: String,
    /// Sample times, s, increasing.
    pub time_s: &'a [f64],
    /// `errors[k][i]`: e_i = q_d,i - q_i at `time_s[k]`, rad (same length as `time_s`).
    pub errors: &'a [[f64; JOINTS]],
}

/// What to draw.
pub struct JointErrorsFigure<'a> {
    /// On top, in bold.
    pub title: String,
    /// The scenario line under the title: plant and controller cases, dt, gains.
    pub subtitle: String,
    /// Row captions in dof order, e.g. "joint1"; a missing name is drawn as "joint<i>".
    pub joint_names: Vec<String>,
    pub series: Vec<ErrorSeries<'a>>,
    /// Drawn as a vertical marker: metrics after this time are "after the transient", s.
    pub transient_s: f64,
}

/// Width and height of the figure, px.
const SIZE: (u32, u32) = (1800, 1560);
/// Height of the title, subtitle and legend, px.
const HEADER_HEIGHT: u32 = 118;
/// The share of a row's width the convergence panel takes, %.
const LEFT_PERCENT: u32 = 36;

/// Colour and dash (length, gap in px; `None` solid) of series i, cycled: distinguishable in
/// colour and in grey. Six looks: every controller of the factory gets its own in one figure.
const LOOKS: [(RGBColor, Option<(i32, i32)>); 6] = [
    (RGBColor(31, 119, 180), None),
    (RGBColor(214, 39, 40), Some((10, 6))),
    (RGBColor(44, 160, 44), Some((3, 4))),
    (RGBColor(148, 103, 189), Some((18, 5))),
    (RGBColor(255, 127, 14), Some((6, 3))),
    (RGBColor(23, 190, 207), Some((2, 8))),
];

/// Writes the figure to `path` (`.png` or `.svg`).
pub fn plot_joint_errors(path: &Path, figure: &JointErrorsFigure<'_>) -> Result<(), ReportError> {
    render(path, SIZE, figure)
}

impl Figure for JointErrorsFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        draw(root, self)
    }
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The time windows of the two columns, s.
struct Windows {
    /// From the start to twice the transient (or 5% of the run without one).
    convergence: (f64, f64),
    /// From the end of the transient to the end (the whole run if nothing is after it).
    steady: (f64, f64),
    /// Where the marker goes, if inside the run.
    transient: Option<f64>,
}

impl Windows {
    fn new(figure: &JointErrorsFigure<'_>) -> Self {
        let (t0, t1) = figure
            .series
            .iter()
            .flat_map(|s| s.time_s.iter().copied())
            .filter(|t| t.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
                (lo.min(t), hi.max(t))
            });
        let (t0, t1) = if t0 < t1 { (t0, t1) } else { (0.0, 1.0) };
        let tr = figure.transient_s;
        let transient = (tr.is_finite() && tr > t0 && tr < t1).then_some(tr);
        match transient {
            Some(tr) => Windows {
                convergence: (t0, (t0 + 2.0 * (tr - t0)).min(t1)),
                steady: (tr, t1),
                transient,
            },
            None if tr.is_finite() && tr >= t1 => Windows {
                convergence: (t0, t1),
                steady: (t0, t1),
                transient: None,
            },
            None => Windows {
                convergence: (t0, t0 + 0.05 * (t1 - t0)),
                steady: (t0, t1),
                transient: None,
            },
        }
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &JointErrorsFigure<'_>,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (header, body) = root.split_vertically(HEADER_HEIGHT);
    draw_header(&header, figure)?;

    let windows = Windows::new(figure);
    let rows = body.split_evenly((JOINTS, 1));
    for (joint, row) in rows.iter().enumerate() {
        let name = figure
            .joint_names
            .get(joint)
            .cloned()
            .unwrap_or_else(|| format!("joint{}", joint + 1));
        let (w, _) = row.dim_in_pixel();
        let (left, right) = row.split_horizontally(w * LEFT_PERCENT / 100);
        let (a, b) = windows.convergence;
        draw_panel(
            &left,
            figure,
            joint,
            format!("{name}: convergence, {} to {} s", seconds(a), seconds(b)),
            windows.convergence,
            windows.transient,
        )?;
        let steady_caption = match windows.transient {
            Some(tr) => format!("{name}: after the transient, t ≥ {} s", seconds(tr)),
            None => format!("{name}: the whole run"),
        };
        draw_panel(&right, figure, joint, steady_caption, windows.steady, None)?;
    }
    Ok(())
}

/// Title, subtitle and the legend of all panels.
fn draw_header<DB: DrawingBackend>(
    header: &DrawingArea<DB, Shift>,
    figure: &JointErrorsFigure<'_>,
) -> DrawResult<DB> {
    header.draw(&Text::new(
        figure.title.clone(),
        (20, 12),
        ("sans-serif", 26).into_font().style(FontStyle::Bold),
    ))?;
    header.draw(&Text::new(
        figure.subtitle.clone(),
        (20, 48),
        ("sans-serif", 18).into_font(),
    ))?;
    let font: TextStyle = ("sans-serif", 18).into();
    let (mut x, y) = (20, 92);
    for (index, s) in figure.series.iter().enumerate() {
        let (color, dash) = LOOKS[index % LOOKS.len()];
        let sample = vec![(x, y), (x + 48, y)];
        match dash {
            None => header.draw(&PathElement::new(sample, color.stroke_width(3)))?,
            Some((size, gap)) => header.draw(&DashedPathElement::new(
                sample,
                size,
                gap,
                color.stroke_width(3),
            ))?,
        }
        header.draw(&Text::new(s.label.clone(), (x + 58, y - 10), font.clone()))?;
        let (text_w, _) = header.estimate_text_size(&s.label, &font)?;
        x += 58 + text_w as i32 + 40;
    }
    let note = "e_i = q_d,i - q_i; left: the start, right: after the transient (its own y scale)";
    header.draw(&Text::new(
        note,
        (x + 20, y - 9),
        ("sans-serif", 16).into_font().color(&BLACK.mix(0.6)),
    ))
}

/// The samples of joint `joint` with `a <= t <= b`, finite, rad.
fn samples<'s>(
    time: &'s [f64],
    errors: &'s [[f64; JOINTS]],
    joint: usize,
    (a, b): (f64, f64),
) -> impl Iterator<Item = (f64, f64)> + 's {
    time.iter()
        .zip(errors)
        .map(move |(&t, e)| (t, e[joint]))
        .filter(move |&(t, e)| t >= a && t <= b && e.is_finite())
}

/// The unit in which `max_abs` (rad) is at least 1 and below 1000: (factor from rad, name).
fn unit_for(max_abs: f64) -> (f64, &'static str) {
    if max_abs >= 1.0 {
        (1.0, "rad")
    } else if max_abs >= 1e-3 {
        (1e3, "mrad")
    } else if max_abs >= 1e-6 {
        (1e6, "µrad")
    } else {
        (1e9, "nrad")
    }
}

/// "0.1", "0.25", "5": a time for a caption, without trailing zeros.
fn seconds(t: f64) -> String {
    let text = format!("{t:.4}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// One panel: every series' e_joint over `window`, with an optional vertical marker.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    figure: &JointErrorsFigure<'_>,
    joint: usize,
    caption: String,
    (a, b): (f64, f64),
    marker: Option<f64>,
) -> DrawResult<DB> {
    let all = || {
        figure
            .series
            .iter()
            .flat_map(move |s| samples(s.time_s, s.errors, joint, (a, b)))
    };
    let max_abs = all().fold(0.0f64, |m, (_, e)| m.max(e.abs()));
    let (scale, unit) = unit_for(max_abs);
    // Zero always on the axis; 1 display unit of span at least (all-zero data).
    let (lo, hi) = padded_range(
        all().map(|(_, e)| e * scale).chain(std::iter::once(0.0)),
        1.0,
        0.06,
    );

    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 17))
        .margin_left(8)
        .margin_right(22)
        .margin_bottom(4)
        .x_label_area_size(40)
        .y_label_area_size(78)
        .build_cartesian_2d(a..b, lo..hi)?;
    let x_ticks = tick_formatter(b - a);
    let y_ticks = tick_formatter(hi - lo);
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(format!("e{} [{unit}]", joint + 1))
        .x_label_formatter(&x_ticks)
        .y_label_formatter(&y_ticks)
        .x_labels(8)
        .y_labels(6)
        .axis_desc_style(("sans-serif", 15))
        .label_style(("sans-serif", 13))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()?;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(a, 0.0), (b, 0.0)],
        BLACK.mix(0.35).stroke_width(1),
    )))?;

    if let Some(t) = marker.filter(|t| *t > a && *t < b) {
        chart.draw_series(std::iter::once(DashedPathElement::new(
            vec![(t, lo), (t, hi)],
            6,
            4,
            BLACK.mix(0.7).stroke_width(2),
        )))?;
        // The label goes in the half away from zero, where the curves are after the transient.
        let label_y = if hi.abs() >= lo.abs() {
            hi - 0.04 * (hi - lo)
        } else {
            lo + 0.14 * (hi - lo)
        };
        chart.draw_series(std::iter::once(Text::new(
            "transient ends: metrics after",
            (t + 0.01 * (b - a), label_y),
            ("sans-serif", 13).into_font().color(&BLACK.mix(0.7)),
        )))?;
    }

    for (index, s) in figure.series.iter().enumerate() {
        let points: Vec<(f64, f64)> = samples(s.time_s, s.errors, joint, (a, b))
            .map(|(t, e)| (t, e * scale))
            .collect();
        draw_curve(&mut chart, points, index)?;
    }
    Ok(())
}

/// Series `index`'s curve in its colour and dash.
fn draw_curve<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: Vec<(f64, f64)>,
    index: usize,
) -> DrawResult<DB> {
    let (color, dash) = LOOKS[index % LOOKS.len()];
    let style = color.stroke_width(2);
    match dash {
        None => chart.draw_series(LineSeries::new(points, style))?,
        Some((size, gap)) => chart.draw_series(DashedLineSeries::new(points, size, gap, style))?,
    };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// e(t) = e0 (1 + w t) exp(-w t) + a sin(2 pi f t): the critically damped decay of an
    /// initial offset plus a small periodic disturbance, per joint.
    fn synthetic(e0: f64, w: f64, amplitude: f64, time: &[f64]) -> Vec<[f64; JOINTS]> {
        time.iter()
            .map(|&t| {
                let mut e = [0.0; JOINTS];
                for (i, value) in e.iter_mut().enumerate() {
                    let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                    let f = 13.0 + 2.0 * i as f64;
                    *value = sign * e0 * (1.0 + w * t) * (-w * t).exp()
                        + amplitude
                            * (1.0 + 0.5 * i as f64)
                            * (std::f64::consts::TAU * f * t).sin();
                }
                e
            })
            .collect()
    }

    #[test]
    fn units_and_captions() {
        assert_eq!(unit_for(2e-3), (1e3, "mrad"));
        assert_eq!(unit_for(3e-6), (1e6, "µrad"));
        assert_eq!(unit_for(0.0).1, "nrad");
        assert_eq!(seconds(0.1), "0.1");
        assert_eq!(seconds(5.0), "5");
    }

    #[test]
    fn draws_png_and_svg() {
        // 1 s at 4000 samples: two controllers converging from 2 mrad, the first with a
        // larger steady oscillation (as IDPD under a cutting-force error against IDPD-HC).
        let time: Vec<f64> = (0..4000).map(|k| k as f64 * 2.5e-4).collect();
        let idpd = synthetic(2e-3, 150.0, 4e-6, &time);
        let idpd_hc = synthetic(2e-3, 150.0, 1e-6, &time);
        let figure = JointErrorsFigure {
            title: "Joint errors: IDPD vs IDPD-HC (synthetic)".into(),
            subtitle:
                "plant: Table 2 case 1, controllers: case 2; dt = 0.25 ms; Kp = 22500, Kd = 300"
                    .into(),
            joint_names: (1..=JOINTS).map(|i| format!("joint{i}")).collect(),
            series: vec![
                ErrorSeries {
                    label: "IDPD".into(),
                    time_s: &time,
                    errors: &idpd,
                },
                ErrorSeries {
                    label: "IDPD-HC".into(),
                    time_s: &time,
                    errors: &idpd_hc,
                },
            ],
            transient_s: 0.1,
        };
        // MILLSIM_PLOT_DIR keeps the files for a look; otherwise a scratch directory.
        let keep = std::env::var_os("MILLSIM_PLOT_DIR");
        let dir = match &keep {
            Some(dir) => std::path::PathBuf::from(dir),
            None => {
                std::env::temp_dir().join(format!("millsim-joint-errors-{}", std::process::id()))
            }
        };
        std::fs::create_dir_all(&dir).unwrap();
        let png = dir.join("joint_errors.png");
        let svg = dir.join("joint_errors.svg");
        plot_joint_errors(&png, &figure).unwrap();
        plot_joint_errors(&svg, &figure).unwrap();

        let png_size = std::fs::metadata(&png).unwrap().len();
        assert!(png_size > 10_000, "PNG of {png_size} bytes");
        // The SVG backend writes each text element's content on a line of its own; whole lines,
        // since "IDPD" is also part of "IDPD-HC" and of the title.
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        let lines: Vec<&str> = svg_text.lines().map(str::trim).collect();
        for needle in [
            "time [s]",
            "e1 [mrad]",
            "e6 [µrad]",
            "IDPD",
            "IDPD-HC",
            "transient ends: metrics after",
        ] {
            assert!(lines.contains(&needle), "the SVG lacks the text {needle:?}");
        }
        assert!(matches!(
            plot_joint_errors(&dir.join("a.pdf"), &figure),
            Err(ReportError::UnsupportedFormat { .. })
        ));
        if keep.is_none() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
