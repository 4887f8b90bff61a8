//! The integration tests: one test binary, so the crate is linked once for all of them and
//! their tests share one process whose test threads keep both cores busy (`cargo test` runs
//! test binaries one after another). Each module is one file of `tests/`, named for what it
//! checks; run one with `cargo test --release --test integration <module>::`.

mod common;

mod bench_cli;
mod bench_memory;
mod control_closed_form;
mod crosscheck_edge_models;
mod crosscheck_mujoco;
mod crosscheck_scales;
mod custom_controller;
mod defaults_unchanged;
mod dynamics_identities;
mod emit_golden;
mod emit_roundtrip;
mod error_table;
mod forces_cli;
mod fuzz_parsers;
mod import_graph;
mod lobes;
mod lockstep_mujoco;
mod log_diff;
mod log_streaming;
mod malformed_inputs;
mod mcap_log;
mod model_validation;
mod observer_closed_form;
mod output_dirs;
mod path_cli;
mod path_ik;
mod plant_bridge;
mod plant_mismatch;
mod plant_stepping;
mod plugin_controller;
mod readme;
mod regenerative;
mod sensing_runs;
mod source_size;
mod sweep;
mod trajectory_twin;
mod urdf_merge;
mod user_inputs;
