//! The `millsim` command line. Each subcommand lives in its own file with its arguments;
//! this file only dispatches and turns errors into a message and a non-zero exit.

mod bench;
mod bench_controllers;
mod bench_rows;
mod check;
mod crosscheck;
mod diff;
mod emit;
mod forces;
mod lobes;
mod path;
mod report;
mod run;
mod study;
mod sweep;
mod twin;

use crate::control::{ControllerSpec, CONTROLLER_NAMES};
use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "millsim",
    version = VERSION,
    about = "MuJoCo-backed validation harness for robotic milling controllers",
    long_about = "MuJoCo-backed validation harness for robotic milling controllers.\n\n\
        The built-in model is the 6-DOF milling robot of Table 1 of the seed paper \
        (models/table1_robot.toml). Run `python/setup.sh` once to create the project's \
        Python environment (.venv with MuJoCo)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    // `about` rather than a doc comment on the commands whose arguments carry a long_about:
    // a doc comment here would also reset that long_about, and `--help` would lose it.
    #[command(
        about = "Compare our kinematics and dynamics with MuJoCo (and Pinocchio when installed)"
    )]
    Crosscheck(crosscheck::Args),
    /// Write the model as MJCF and URDF next to the model file.
    Emit(emit::Args),
    /// Cutting forces of the mechanistic milling model over spindle revolutions.
    Forces(forces::Args),
    #[command(
        about = "Stability lobe diagrams of a modal tool: zeroth-order approximation, semi-discretization and the time domain on a MuJoCo plant"
    )]
    Lobes(lobes::Args),
    /// Run one controller in lockstep with the MuJoCo plant on a scenario.
    Run(run::RunArgs),
    /// Run several controllers (default IDPD and IDPD-HC) on the scenario, compare them, draw
    /// the paper's Fig. 7.
    Compare(run::CompareArgs),
    /// Every condition of a study directory (default models/studies/robustness) with every
    /// controller: where IDPD-HC stops winning, and which estimator wins there.
    Study(study::Args),
    /// Many runs: a grid or random draws of scenario keys times the controllers, on local
    /// worker processes or on Ray; resumable; results.csv, results.parquet and a plot.
    Sweep(sweep::Args),
    /// The local sweep engine's worker process (tasks on stdin, results on stdout).
    #[command(hide = true)]
    SweepWorker,
    /// Rerun the scenario of a metrics file and fail when a metric drifts (a CI gate).
    Check(check::Args),
    #[command(
        about = "The tool path (inward spiral on the workpiece) and its inverse kinematics, checked"
    )]
    Path(path::Args),
    /// Metrics and the Fig. 7 plot recomputed from MCAP run logs alone.
    Report(report::Args),
    /// What a lockstep step costs, against MuJoCo's bare mj_step and a plain-Python loop.
    Bench(bench::Args),
    #[command(
        about = "Two run logs compared step by step; exit 1 when a field deviates beyond the tolerance"
    )]
    Diff(diff::Args),
}

/// `millsim --version`: the crate's version and the commit it was built from.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("MILLSIM_GIT_COMMIT"),
    ")"
);

/// The `millsim` binary's entry point.
pub fn main() -> ExitCode {
    ExitCode::from(main_with_args(std::env::args_os()))
}

/// Runs one command line (`args` begins with the program's name) and returns the exit
/// status: what the binary and the Python package's `millsim` command both call.
pub fn main_with_args<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    crate::output::ignore_file_size_signal();
    crate::output::default_broken_pipe_signal();
    crate::run::report_crashes();
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(error) => {
            // --help and --version print to stdout and exit 0; a usage error to stderr, 2.
            let _ = error.print();
            return u8::try_from(error.exit_code()).unwrap_or(2);
        }
    };
    let result = match cli.command {
        Command::Crosscheck(args) => crosscheck::run(args),
        Command::Emit(args) => emit::run(args),
        Command::Forces(args) => forces::run(args),
        Command::Lobes(args) => lobes::run(args),
        Command::Run(args) => run::run(args),
        Command::Compare(args) => run::compare(args),
        Command::Check(args) => check::run(args),
        Command::Study(args) => study::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::SweepWorker => sweep::worker(),
        Command::Path(args) => path::run(args),
        Command::Report(args) => report::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Diff(args) => diff::run(args),
    };
    match result {
        Ok(()) => 0,
        // 128 + SIGINT, as a shell reports a process stopped by Ctrl-C.
        Err(crate::Error::Interrupted(message)) => {
            eprintln!("millsim: {message}");
            130
        }
        // A request the command line cannot make: clap's exit code for a bad flag.
        Err(crate::Error::Usage(message)) => {
            eprintln!("error: {}", crate::model::one_line(&message));
            2
        }
        // A failed check prints its report, over several lines on purpose.
        Err(error @ crate::Error::CheckFailed(_)) => {
            eprintln!("error: {error}");
            1
        }
        Err(error) => {
            // Every message already carries its cause (file, key, value, fix), on one line
            // (a value it echoes may hold a line break).
            eprintln!("error: {}", crate::model::one_line(&error.to_string()));
            1
        }
    }
}

/// clap's parser of a controller name: a built-in, `python:MODULE:CLASS` or `plugin:PATH`
/// ([`ControllerSpec::parse`]; its error names the forms). The name is kept as given: it
/// keys the run in metrics.json.
fn controller_name(text: &str) -> Result<String, String> {
    ControllerSpec::parse(text)
        .map(|_| text.to_string())
        .map_err(|e| e.to_string())
}

/// The help of a flag that takes controller names: `what`, then the names it takes (the
/// built-ins from [`CONTROLLER_NAMES`], so the list cannot fall behind them).
fn controller_help(what: &str) -> String {
    format!(
        "{what}: {}, python:MODULE:CLASS (a Python class) or plugin:PATH.so (a C library, \
         include/millsim_controller.h)",
        CONTROLLER_NAMES.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `millsim C --help` shows the long description of C's arguments, not only the one line
    /// of the command list.
    #[test]
    fn long_help_keeps_the_commands_long_descriptions() {
        use clap::CommandFactory;
        let mut cli = Cli::command();
        for (name, needle) in [
            ("path", "Newton"),
            ("lobes", "semi-discretization (Insperger"),
            ("crosscheck", "Pinocchio"),
            ("diff", "tolerance"),
        ] {
            let command = cli.find_subcommand_mut(name).expect(name);
            let long = command.render_long_help().to_string();
            let long_about = command.get_long_about().map(|s| s.to_string());
            assert!(long_about.is_some(), "{name} has no long about");
            assert!(long.contains(needle), "{name}: {long}");
        }
    }

    #[test]
    fn controller_flags_take_the_three_kinds_of_name_and_list_them() {
        for good in [
            "idpd",
            "idpd-rls",
            "plugin:./libidpd.so",
            "python:my.mod:Pd",
        ] {
            assert_eq!(controller_name(good).as_deref(), Ok(good));
        }
        let refused = controller_name("nope").unwrap_err();
        assert!(
            refused.contains("'nope'") && refused.contains("plugin:PATH.so"),
            "{refused}"
        );
        let help = controller_help("The controller");
        for name in CONTROLLER_NAMES {
            assert!(help.contains(name), "{help}");
        }
        assert!(help.contains("python:MODULE:CLASS") && help.contains("plugin:PATH.so"));
    }
}
