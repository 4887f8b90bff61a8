//! Reports for a person: plots (and later metrics tables) of what the harness computed.
//!
//! - [`forces_plot`]: the cutting load over spindle revolutions, one panel per component,
//!   in the manner of Fig. 6 of the seed paper.
//! - [`joint_errors_plot`]: the joint errors of each controller over time, one row per joint
//!   (convergence and after the transient), in the manner of Fig. 7 of the seed paper.
//! - [`path_plot`]: the tool path on the workpiece (top view) and the joint reference q_d(t).
//! - [`twin_plot`]: the trajectory twin's differences and bounds over time.
//! - [`lobes_plot`]: stability lobes, critical depth against spindle speed.
//! - [`vibration_plot`]: a regenerative run's tip vibration and its spectrum.
//! - [`plot_common`]: fonts, tick labels and axis ranges shared by the plots.

pub mod forces_plot;
pub mod joint_errors_plot;
pub mod lobes_plot;
pub mod path_plot;
pub mod plot_common;
pub mod sweep_plot;
pub mod twin_plot;
pub mod vibration_plot;

/// Errors of writing a report file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("plot file {path}: unknown format (the file name must end in .png or .svg)")]
    UnsupportedFormat { path: String },
    #[error("cannot draw plot {path}: {message}")]
    Draw { path: String, message: String },
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}
