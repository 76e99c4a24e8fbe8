//! The `territory` command line: parsing (clap) and the commands. Each command reads
//! its inputs, calls the library and prints; errors come back as one line.

mod common;
mod evaluate;
mod loadgen;
mod references;
mod reproduce;
mod serve;
mod solve;
mod tournament;
pub(crate) mod train;

use clap::{Parser, Subcommand};

pub use common::CliError;

/// The guarding-a-territory game: exact solutions, the paper's learners, and a server.
#[derive(Debug, Parser)]
#[command(name = "territory", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the game server: REST and gRPC, with the reference policies ready.
    Serve(Box<serve::ServeArgs>),
    /// Drive a running server with concurrent agents and report steps/s and latency.
    Loadgen(loadgen::LoadgenArgs),
    /// Solve a game exactly (Shapley value iteration): the value and both Nash policies.
    Solve(solve::SolveArgs),
    /// Train a defender and an invader against each other and save both policies and the learning curve.
    Train(train::TrainArgs),
    /// Evaluate a defender against an invader: exact mean terminal distance, rates and exploitability.
    Evaluate(evaluate::EvaluateArgs),
    /// Run the paper's experiments and write curves, figures and a report.
    Reproduce(reproduce::ReproduceArgs),
    /// Run a round-robin tournament of policies and learners in process and print the standings.
    Tournament(tournament::TournamentArgs),
    /// Build (or check) the reference policies the server serves, as policy documents.
    References(references::ReferencesArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Serve(a) => serve::run(*a),
        Command::Loadgen(a) => loadgen::run(a),
        Command::Solve(a) => solve::run(a),
        Command::Train(a) => train::run(a),
        Command::Evaluate(a) => evaluate::run(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Tournament(a) => tournament::run(a),
        Command::References(a) => references::run(a),
    }
}
