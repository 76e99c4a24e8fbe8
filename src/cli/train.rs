//! `territory train`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use super::common::{CliError, GameArgs, player, write};
use crate::game::{Game, Role};
use crate::learn::{Learner, TrainConfig, train, trained_policy};
use crate::report::curve_csv;

/// The learners, as `train --help` lists them.
pub const LEARNERS_HELP: &str = "\
Learners (ALGO, or ALGO:key=value,... to change parameters; ALGO:constants=NAME starts from a named set):
  minimax-q    Minimax-Q (Littman 1994). Defaults: exploration 0.2, per-visit rate (H+1)/(H+n) per
               (state, action, opponent action), H = 1/(1-discount). constants=paper: one rate, 1.0
               decaying geometrically to 0.01 over 10^6 updates (the paper's).
  wolf-phc     WoLF-PHC (Bowling & Veloso 2002). Defaults: exploration 0.05, alpha = 1/(10 + t/10000),
               delta_win = 1/(100 + t), delta_lose = 2 delta_win, t = visits of the state.
               constants=openspiel (OpenSpiel's), constants=reproduction (what `reproduce` runs).
  phc          Policy hill-climbing (Bowling & Veloso 2002), WoLF-PHC's defaults with one step.
               constants=openspiel.
  q-learning   Independent Q-learning (Watkins 1989): greedy, pure policies. Defaults as minimax-q's.
               constants=paper.
  nash-q       Optimistic Nash Q-learning (Bai, Jin & Yu 2020): upper and lower joint-action tables with
               visit-count bonuses; acts optimistically, shows the pessimistic policy. Defaults:
               exploration 0.1, bonus 0.01 (of the return range), per-visit rate as minimax-q's.
  smooth-fp    Smooth fictitious play over per-state matrix games (Sayin, Parise & Ozdaglar 2022;
               Baudin & Laraki 2022): a softmax response to a belief about the opponent; shows its
               average play. Defaults: temperature 0.1 (of the return range, / sqrt(visits)),
               exploration 0.1 fading over 100 visits.
  model-based  The model-based baseline: the transition table estimated from its samples, solved by
               value iteration, unseen joint actions optimistic (R-max, Brafman & Tennenholtz 2002).
               Defaults: exploration 0.2, a full plan whenever the samples double.
Fixed players: random, nash (the exact solution), fixed-0.8-right (the paper's invader), or a policy file.
Defaults are the parameters that converge in self-play with random starts on both presets and on other
grids of the family (README: the learner table, with each learner's iterations to NashConv 0.05).";

/// Arguments of `territory train`.
#[derive(Debug, Args)]
#[command(after_long_help = LEARNERS_HELP)]
pub struct TrainArgs {
    #[command(flatten)]
    pub game: GameArgs,
    /// The defender: minimax-q, wolf-phc, phc, q-learning, nash-q, smooth-fp, model-based,
    /// random, nash, or a policy file; parameters as ALGO:key=value,key=value (e.g.
    /// wolf-phc:exploration=0.1, wolf-phc:constants=openspiel). `--help` describes each.
    #[arg(long, value_name = "ALGO")]
    pub defender: String,
    /// The invader: as --defender, plus fixed-0.8-right (the paper's fixed invader).
    #[arg(long, value_name = "ALGO")]
    pub invader: String,
    /// Iterations: joint moves, each followed by both players' updates.
    #[arg(long, value_name = "N")]
    pub iterations: u64,
    /// Seed of the run; the same seed and arguments give the same numbers.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Test the frozen policies every N iterations (0: only at the start and the end).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub eval_every: u64,
    /// Test episodes per test, from the game's start, capped at the game's max_steps.
    #[arg(long, value_name = "K", default_value_t = 1000)]
    pub eval_episodes: u32,
    /// Start learning episodes at random valid positions instead of the game's start.
    #[arg(long)]
    pub random_starts: bool,
    /// Leave out the exact NashConv of each test (best responses against the solver's
    /// values, from the start and over every start): for grids too large to solve quickly.
    #[arg(long)]
    pub no_exact: bool,
    /// Where to write defender.json, invader.json and curve.csv
    /// (default: runs/<game>-<defender>-<invader>-seed<S>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The largest training budget the command accepts.
pub const MAX_ITERATIONS: u64 = 100_000_000_000;

fn slug(s: &str) -> String {
    let base = s.rsplit('/').next().unwrap_or(s);
    let base = base
        .split(':')
        .next()
        .unwrap_or(base)
        .trim_end_matches(".json");
    base.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

pub fn run(args: TrainArgs) -> Result<(), CliError> {
    let (spec, name) = args.game.spec()?;
    if args.iterations == 0 || args.iterations > MAX_ITERATIONS {
        return Err(CliError::new(format!(
            "--iterations must be between 1 and {MAX_ITERATIONS}, got {}",
            args.iterations
        )));
    }
    if args.eval_episodes == 0 {
        return Err(CliError::new(
            "--eval-episodes must be at least 1 (each test plays that many episodes)",
        ));
    }
    let game = Game::new(spec);
    let mut defender = player(&args.defender, &game, Role::Defender, None)?;
    let mut invader = player(&args.invader, &game, Role::Invader, None)?;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-{}-{}-seed{}",
            slug(&name),
            slug(&args.defender),
            slug(&args.invader),
            args.seed
        ))
    });
    std::fs::create_dir_all(&out)
        .map_err(|e| CliError::new(format!("cannot create {}: {e}", out.display())))?;
    let config = TrainConfig {
        iterations: args.iterations,
        seed: args.seed,
        random_starts: args.random_starts,
        eval_every: args.eval_every,
        eval_at: Vec::new(),
        eval_episodes: args.eval_episodes,
        learn_max_steps: None,
        exact: !args.no_exact,
    };
    let bar = if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(args.iterations);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} iterations ({per_sec}, eta {eta})",
            )
            .expect("a valid template"),
        );
        Some(bar)
    } else {
        None
    };
    let started = Instant::now();
    let run = train(
        &game,
        &mut defender,
        &mut invader,
        &config,
        &mut |done, _| {
            if let Some(b) = &bar {
                b.set_position(done);
            }
        },
    );
    let seconds = started.elapsed().as_secs_f64();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    for (role, learner) in [
        ("defender", &defender as &dyn Learner),
        ("invader", &invader),
    ] {
        let policy = trained_policy(learner, &game, &config);
        let text = serde_json::to_string_pretty(&policy.to_json()).expect("JSON");
        write(&out.join(format!("{role}.json")), text + "\n")?;
    }
    write(&out.join("curve.csv"), curve_csv(&game, &run.curve))?;
    let last = run.curve.last().expect("the curve has a last point");
    let nash_conv = match (last.nash_conv, last.nash_conv_all_starts) {
        (Some(a), Some(b)) => format!(", NashConv {a:.4} from the start, {b:.4} over all starts"),
        _ => String::new(),
    };
    println!(
        "trained {} (defender) vs {} (invader) on {name}: {} iterations in {:.2} s ({:.0} iterations/s), {} episodes; last test: mean distance {:.3}, capture {:.3}, invasion {:.3}{nash_conv}; wrote {}",
        defender.algorithm(),
        invader.algorithm(),
        args.iterations,
        seconds,
        args.iterations as f64 / seconds.max(1e-9),
        run.episodes,
        last.mean_distance,
        last.capture_rate,
        last.invasion_rate,
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::LEARNERS_HELP;
    use crate::learn::{ALGORITHMS, constants};

    /// `train --help` names every algorithm and every named set of constants.
    #[test]
    fn the_help_lists_every_learner_and_named_set() {
        for (_, name) in ALGORITHMS {
            assert!(
                LEARNERS_HELP.contains(name),
                "{name} is missing from the help"
            );
        }
        for c in constants::NAMED {
            let named = format!("constants={}", c.name);
            assert!(LEARNERS_HELP.contains(&named), "{named} is missing");
        }
    }
}
