//! The `territory` binary: parse the command line, run the command, report one line on error.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = territory::cli::Cli::parse();
    match territory::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
