//! Reports for a person: plots (and later metrics tables) of what the harness computed.
//!
//! - [`forces_plot`]: the cutting load over spindle revolutions, one panel per component,
//!   in the manner of Fig. 6 of the seed paper.

pub mod forces_plot;

/// Errors of writing a report file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("plot file {path}: unknown format (the file name must end in .png or .svg)")]
    UnsupportedFormat { path: String },
    #[error("cannot draw plot {path}: {message}")]
    Draw { path: String, message: String },
}
