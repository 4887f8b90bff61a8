//! The run API: one request in (a scenario and its overrides, the controllers, where the
//! outputs go), one report out (the metrics of every controller, how each run ended, the
//! files written). `millsim run`, `millsim compare`, `millsim sweep` and the Python package
//! are thin layers over [`execute`]; `study`, `check` and `bench` use the steps below it
//! ([`prepare_scenario`], [`run_controller_to_end`]).
//!
//! What a request does, in order: the scenario is loaded and overridden (the `--set`
//! settings, then the named overrides such as `--duration`) and validated as a whole; the
//! output directory is claimed (`crate::output`: one command per directory); the robot file
//! is loaded, the path planned and the nominal MJCF (with a plant mismatch, also the plant's
//! own) emitted there; each controller runs in lockstep with a fresh MuJoCo plant, its log
//! (when asked) finished however the run ends; `DIR/metrics.json` is written whole; with a
//! plot, the logs are checked to reproduce the metrics bit for bit and Fig. 7 is drawn from
//! them.

mod arm;
mod controller;
mod files;
mod memo;
mod prepare;
mod request;
mod series;
mod signals;

pub use arm::{placement_lines, PlantSource};
pub use controller::{
    diverged, log_settings, run_controller, run_controller_logged, run_controller_to_end,
    run_controller_with, Finished, LogFormat, RunOptions,
};
pub use files::{
    check_log_reproduces, draw_fig7, metrics_text, write_metrics, MetricsFile, PLOT_POINTS,
};
pub use prepare::{prepare_scenario, Prepared, RunParts, PATH_NODES_PER_SECOND};
pub use request::{
    default_log, default_out, execute, resolve_scenario, CustomController, Logs, OnDivergence,
    RunReport, RunRequest, ScenarioSource, TimingOverrides,
};
pub use series::{RunSeries, SeriesSink};
pub use signals::{
    install_interrupt_handler, interrupt_flag, report_crashes, single_threaded_blas,
};
