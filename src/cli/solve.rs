//! `territory solve`.

use std::collections::BTreeMap;
use std::time::Instant;

use clap::Args;
use serde_json::json;

use super::common::{CliError, GameArgs};
use crate::game::{Game, Role};
use crate::solve::{SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, shapley};

/// Arguments of `territory solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    #[command(flatten)]
    pub game: GameArgs,
    /// Guaranteed bound on the error of every state value.
    #[arg(long, default_value_t = SHAPLEY_TOLERANCE)]
    pub tolerance: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A role's start-state policy as action name -> probability.
pub fn start_policy(
    game: &Game,
    table: &crate::policy::PolicyTable,
    s: u32,
) -> BTreeMap<&'static str, f64> {
    game.spec()
        .actions(table.role())
        .iter()
        .zip(table.probs(s))
        .map(|(a, p)| (a.name(), *p))
        .collect()
}

pub fn run(args: SolveArgs) -> Result<(), CliError> {
    let (spec, name) = args.game.spec()?;
    if !(args.tolerance > 0.0 && args.tolerance.is_finite()) {
        return Err(CliError::new(format!(
            "--tolerance must be a positive number, got {}",
            args.tolerance
        )));
    }
    let game = Game::new(spec);
    let started = Instant::now();
    let nash = shapley(&game, args.tolerance, SHAPLEY_MAX_SWEEPS);
    let seconds = started.elapsed().as_secs_f64();
    let value = nash.start_value(&game);
    let start = game.start_state();
    let policies = start.map(|s| {
        (
            start_policy(&game, &nash.defender, s),
            start_policy(&game, &nash.invader, s),
        )
    });
    if args.json {
        let (d, i) = policies.unzip();
        let out = json!({
            "game": game.spec().to_json(),
            "value": value,
            "invader_value": -value,
            "defender_policy": d,
            "invader_policy": i,
            "states": nash.model.len(),
            "sweeps": nash.sweeps,
            "residual": nash.residual,
            "tolerance": nash.tolerance,
            "seconds": seconds,
        });
        println!("{out}");
    } else {
        println!(
            "game {name}: {} live states, solved in {} sweeps ({:.1} ms) to within {:e}",
            nash.model.len(),
            nash.sweeps,
            seconds * 1e3,
            nash.tolerance
        );
        println!("value at the start (defender, discounted): {value:.6}");
        match policies {
            Some((d, i)) => {
                let show = |m: &BTreeMap<&str, f64>, role: Role| {
                    let parts: Vec<String> = game
                        .spec()
                        .actions(role)
                        .iter()
                        .map(|a| format!("{} {:.4}", a.name(), m[a.name()]))
                        .collect();
                    parts.join(", ")
                };
                println!("defender at the start: {}", show(&d, Role::Defender));
                println!("invader at the start:  {}", show(&i, Role::Invader));
            }
            None => println!("(random start: the value is the mean over all valid starts)"),
        }
    }
    Ok(())
}
