//! `territory evaluate`.

use clap::Args;
use serde_json::json;

use super::common::{CliError, GameArgs, player};
use crate::game::{Game, Role};
use crate::learn::{Learner, simulate};
use crate::rng::seeded;
use crate::solve::{
    SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, evaluate_exact, exploitability_both, shapley,
};

/// Arguments of `territory evaluate`. Exploitability is given twice: from the game's start
/// and over every valid start of its grid (the distribution random starts draw from).
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    #[command(flatten)]
    pub game: GameArgs,
    /// The defender: a policy file, or nash, random.
    #[arg(long, value_name = "P")]
    pub defender: String,
    /// The invader: a policy file, or nash, random, fixed-0.8-right.
    #[arg(long, value_name = "P")]
    pub invader: String,
    /// Also play this many episodes (Monte Carlo) beside the exact evaluation.
    #[arg(long, value_name = "K")]
    pub episodes: Option<u32>,
    /// Seed of the simulated episodes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: EvaluateArgs) -> Result<(), CliError> {
    let (spec, name) = args.game.spec()?;
    let game = Game::new(spec);
    let nash = shapley(&game, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS);
    let fixed = |name: &str, role| -> Result<_, CliError> {
        let p = player(name, &game, role, Some(&nash))?;
        if !matches!(p, crate::learn::AnyLearner::Fixed(_)) {
            return Err(CliError::new(format!(
                "--{role}: {name} is a learning algorithm; evaluate takes a policy file or nash, random, fixed-0.8-right"
            )));
        }
        Ok(p.policy_table(&game))
    };
    let d = fixed(&args.defender, Role::Defender)?;
    let i = fixed(&args.invader, Role::Invader)?;
    let exact = evaluate_exact(&game, &d, &i);
    let tol = 1e-10;
    // From the game's start, and over every valid start of its grid (each equally likely).
    let (ex_d, all_d) = exploitability_both(&game, &nash, &d, tol);
    let (ex_i, all_i) = exploitability_both(&game, &nash, &i, tol);
    if args.episodes == Some(0) {
        return Err(CliError::new("--episodes must be at least 1"));
    }
    let simulated = args
        .episodes
        .map(|k| simulate(&game, &d, &i, k, &mut seeded(args.seed)));
    if args.json {
        println!(
            "{}",
            json!({
                "game": name,
                "value": nash.start_value(&game),
                "exact": exact,
                "simulated": simulated.map(|s| json!({"episodes": args.episodes, "seed": args.seed, "result": s})),
                "defender_exploitability": ex_d,
                "invader_exploitability": ex_i,
                "defender_exploitability_all_starts": all_d,
                "invader_exploitability_all_starts": all_i,
                "nash_conv": ex_d + ex_i,
                "nash_conv_all_starts": all_d + all_i,
            })
        );
    } else {
        println!(
            "{} (defender) vs {} (invader) on {name}",
            args.defender, args.invader
        );
        println!(
            "exact: mean terminal distance {:.4}, capture {:.4}, invasion {:.4}, truncated {:.4}, mean steps {:.2}, defender return {:.4}",
            exact.mean_distance,
            exact.capture_rate,
            exact.invasion_rate,
            exact.truncation_rate,
            exact.mean_steps,
            exact.defender_return
        );
        if let Some(s) = simulated {
            println!(
                "simulated ({} episodes, seed {}): mean terminal distance {:.4}, capture {:.4}, invasion {:.4}, truncated {:.4}",
                args.episodes.unwrap_or(0),
                args.seed,
                s.mean_distance,
                s.capture_rate,
                s.invasion_rate,
                s.truncation_rate
            );
        }
        println!(
            "game value {:.6}; exploitability: defender {ex_d:.6}, invader {ex_i:.6}; over all starts: defender {all_d:.6}, invader {all_i:.6}",
            nash.start_value(&game)
        );
    }
    Ok(())
}
