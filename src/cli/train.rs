//! `territory train`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use super::common::{CliError, GameArgs, player, write};
use crate::game::{Game, Role};
use crate::learn::{Learner, TrainConfig, train};
use crate::report::curve_csv;

/// Arguments of `territory train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub game: GameArgs,
    /// The defender: minimax-q, wolf-phc, phc, q-learning, random, nash, or a policy file;
    /// parameters as ALGO:key=value,key=value (e.g. wolf-phc:exploration=0.05).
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
        eval_episodes: args.eval_episodes,
        learn_max_steps: None,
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
        let policy = learner.to_policy(&game, args.iterations, args.seed);
        let text = serde_json::to_string_pretty(&policy.to_json()).expect("JSON");
        write(&out.join(format!("{role}.json")), text + "\n")?;
    }
    write(&out.join("curve.csv"), curve_csv(&game, &run.curve))?;
    let last = run.curve.last().expect("the curve has a last point");
    println!(
        "trained {} (defender) vs {} (invader) on {name}: {} iterations in {:.2} s ({:.0} iterations/s), {} episodes; last test: mean distance {:.3}, capture {:.3}, invasion {:.3}; wrote {}",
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
