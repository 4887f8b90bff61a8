//! Helpers shared by the plots: the bundled fonts and tick labels.
//!
//! Text is drawn with DejaVu Sans from the `dejavu` crate, registered once per process
//! under the family name "sans-serif", so no system font is needed.

use super::ReportError;
use plotters::coord::Shift;
use plotters::prelude::{
    BitMapBackend, DrawingArea, DrawingAreaErrorKind, DrawingBackend, IntoDrawingArea, IntoFont,
    SVGBackend, Text,
};
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::Once;

/// An RGB8 image as PNG bytes, by the encoder and settings plotters saved PNG files with
/// (image 0.24's `PngEncoder::new`: fast compression, adaptive filtering starting from Sub),
/// so that the files are the bytes they were.
fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Sub);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(bytes)
}

/// What a figure's drawing returns on any backend.
pub type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that draws itself on any plotters backend.
pub trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Splits `root` into a header holding `title` (bold) and one line per note, and the body
/// below it, which is returned.
pub fn draw_title_and_notes<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    notes: &[String],
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let header_height = 50 + 24 * notes.len() as u32;
    let (header, body) = root.split_vertically(header_height);
    header.draw(&Text::new(
        title.to_string(),
        (20, 12),
        ("sans-serif", 26).into_font().style(FontStyle::Bold),
    ))?;
    for (i, note) in notes.iter().enumerate() {
        header.draw(&Text::new(
            note.clone(),
            (20, 48 + 24 * i as i32),
            ("sans-serif", 18).into_font(),
        ))?;
    }
    Ok(body)
}

/// Image format, from the file name's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlotFormat {
    Png,
    Svg,
}

impl PlotFormat {
    pub fn from_path(path: &Path) -> Result<Self, ReportError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(PlotFormat::Png),
            Some("svg") => Ok(PlotFormat::Svg),
            _ => Err(ReportError::UnsupportedFormat {
                path: path.display().to_string(),
            }),
        }
    }
}

/// Writes `figure` to `path` (`.png` or `.svg`), `size` pixels.
///
/// Drawn in memory and written whole ([`crate::output::write_file`]): plotters' own file
/// targets write the final name directly, so a reader (or a second run) could meet half an
/// image.
pub fn render(path: &Path, size: (u32, u32), figure: &impl Figure) -> Result<(), ReportError> {
    let format = PlotFormat::from_path(path)?;
    register_fonts();
    let draw_error = |message: String| ReportError::Draw {
        path: path.display().to_string(),
        message,
    };
    let bytes = match format {
        PlotFormat::Png => {
            let (width, height) = size;
            let mut rgb = vec![0u8; 3 * width as usize * height as usize];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                figure.draw(&root).map_err(|e| draw_error(e.to_string()))?;
                root.present().map_err(|e| draw_error(e.to_string()))?;
            }
            encode_png(&rgb, width, height)
                .map_err(|e| draw_error(format!("cannot encode the PNG: {e}")))?
        }
        PlotFormat::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
                figure.draw(&root).map_err(|e| draw_error(e.to_string()))?;
                root.present().map_err(|e| draw_error(e.to_string()))?;
            }
            svg.into_bytes()
        }
    };
    Ok(crate::output::write_file(path, &bytes)?)
}

static FONTS: Once = Once::new();

/// Registers DejaVu Sans (regular and bold) as "sans-serif". Call before drawing text.
pub fn register_fonts() {
    FONTS.call_once(|| {
        // The bundled fonts are valid TrueType files; a failure here would only lose text.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        let _ = register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

/// Tick labels with as many decimals as a fifth of the axis span needs: "250", "1.5".
pub fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
    let decimals = if span.is_finite() && span > 0.0 {
        (-(span / 5.0).log10().floor()).clamp(0.0, 6.0) as usize
    } else {
        0
    };
    move |v: &f64| format!("{v:.decimals$}")
}

/// `(lo, hi)` of the values, widened to at least `min_span` about their middle and padded by
/// `pad` of the span on each side; `(0, 1)` when there are no finite values.
pub fn padded_range(values: impl Iterator<Item = f64>, min_span: f64, pad: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (0.0, 1.0);
    }
    let (mid, span) = (0.5 * (lo + hi), (hi - lo).max(min_span));
    let half = 0.5 * span * (1.0 + 2.0 * pad);
    (mid - half, mid + half)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_and_ranges() {
        assert_eq!(tick_formatter(1000.0)(&250.0), "250");
        assert_eq!(tick_formatter(2.0)(&1.5), "1.5");
        let (lo, hi) = padded_range([1.0, 3.0].into_iter(), 0.0, 0.1);
        assert!((lo - 0.8).abs() < 1e-12 && (hi - 3.2).abs() < 1e-12);
        let (lo, hi) = padded_range([5.0].into_iter(), 1.0, 0.0);
        assert!((lo - 4.5).abs() < 1e-12 && (hi - 5.5).abs() < 1e-12);
        assert_eq!(padded_range(std::iter::empty(), 1.0, 0.0), (0.0, 1.0));
    }
}
