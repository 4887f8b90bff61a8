use std::process::ExitCode;

fn main() -> ExitCode {
    millsim::cli::main()
}
