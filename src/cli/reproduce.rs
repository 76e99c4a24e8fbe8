//! `territory reproduce`.

use std::path::PathBuf;

use clap::Args;

use super::common::CliError;

/// Arguments of `territory reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Small budgets that still show every claim (under a minute on 2 cores).
    #[arg(long)]
    pub quick: bool,
    /// Where to write the curves, figures and report.md.
    #[arg(long, value_name = "DIR", default_value = "reproduction")]
    pub out: PathBuf,
}

pub fn run(args: ReproduceArgs) -> Result<(), CliError> {
    crate::report::reproduce::run(args.quick, &args.out).map_err(CliError::new)
}
