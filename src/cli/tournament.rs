//! `territory tournament`: a round robin of server-side entrants, in process.

use std::path::Path;
use std::time::Instant;

use clap::Args;
use serde_json::json;

use super::common::{CliError, GameArgs, load_policy};
use crate::game::{Game, Role};
use crate::learn::LearnerSpec;
use crate::policy::PolicyTable;
use crate::solve::{NashSolution, shapley};
use crate::tournament::prepare::{Plan, PrepareError, nash_threshold, prepare};
use crate::tournament::{
    EntrantInfo, PairingResult, Standing, Standings, pairing_seed, play_pairing, round_robin,
    standings,
};

/// The reference policies an entrant may name.
pub const REFERENCE_LABELS: [&str; 8] = [
    "nash",
    "random",
    "minimax-q",
    "wolf-phc",
    "q-learning",
    "nash-q",
    "smooth-fp",
    "model-based",
];

/// Arguments of `territory tournament`.
#[derive(Debug, Args)]
#[command(after_help = "ENTRANTS (--entrant, two or more):
  nash | random | minimax-q | wolf-phc | q-learning
        a reference policy pair (minimax-q, wolf-phc and q-learning are trained as the
        server trains its reference policies; presets only)
  NAME=REFERENCE
        the same under another name
  NAME=train:ALGO[:key=value,...][@ITERATIONS]
        a learner trained first in self-play (both roles), e.g. wolf=train:wolf-phc@200000
  NAME=files:DEFENDER.json,INVADER.json
        two policy files")]
pub struct TournamentArgs {
    #[command(flatten)]
    pub game: GameArgs,
    /// An entrant (repeat; see below).
    #[arg(long = "entrant", value_name = "SPEC", required = true)]
    pub entrants: Vec<String>,
    /// Episodes per pairing (a pairing is one entrant defending against another; every
    /// entrant meets every other in both roles).
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Seed of the tournament (each pairing's draws derive from it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Training iterations of `train:` entrants without `@ITERATIONS`.
    #[arg(long, default_value_t = 200_000)]
    pub train_iterations: u64,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// The largest number of episodes per pairing this command plays.
pub const MAX_EPISODES: u32 = 10_000_000;

/// An entrant as parsed from the command line.
#[derive(Clone, Debug, PartialEq)]
pub enum EntrantArg {
    /// A reference pair by label.
    Reference(String),
    /// A learner trained in self-play.
    Train(LearnerSpec, Option<u64>),
    /// Two policy files.
    Files(String, String),
}

/// Parses `SPEC` into a name and an entrant.
pub fn parse_entrant(spec: &str) -> Result<(String, EntrantArg), String> {
    let (name, source) = match spec.split_once('=') {
        Some((n, s)) if !n.contains(':') => (Some(n.to_string()), s),
        _ => (None, spec),
    };
    let entrant = if let Some(rest) = source.strip_prefix("train:") {
        let (learner, iterations) = match rest.rsplit_once('@') {
            Some((l, n)) => (
                l,
                Some(n.parse::<u64>().map_err(|_| {
                    format!("entrant {spec:?}: @{n} is not a number of iterations")
                })?),
            ),
            None => (rest, None),
        };
        let learner: LearnerSpec = learner
            .parse()
            .map_err(|e| format!("entrant {spec:?}: {e}"))?;
        EntrantArg::Train(learner, iterations)
    } else if let Some(rest) = source.strip_prefix("files:") {
        let (d, i) = rest
            .split_once(',')
            .ok_or_else(|| format!("entrant {spec:?}: files: takes DEFENDER.json,INVADER.json"))?;
        EntrantArg::Files(d.to_string(), i.to_string())
    } else if REFERENCE_LABELS.contains(&source) {
        EntrantArg::Reference(source.to_string())
    } else {
        return Err(format!(
            "entrant {spec:?}: expected one of {}, NAME=train:ALGO[@N] or NAME=files:D.json,I.json",
            REFERENCE_LABELS.join(", ")
        ));
    };
    let name = name.unwrap_or_else(|| match &entrant {
        EntrantArg::Reference(l) => l.clone(),
        EntrantArg::Train(s, _) => s.algorithm.name().to_string(),
        EntrantArg::Files(d, _) => Path::new(d)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| d.clone()),
    });
    if name.is_empty()
        || name.len() > 64
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(format!(
            "entrant {spec:?}: a name is 1 to 64 letters, digits, '-', '_' or '.'"
        ));
    }
    Ok((name, entrant))
}

pub fn run(args: TournamentArgs) -> Result<(), CliError> {
    let (spec, game_label) = args.game.spec()?;
    let preset_name = args.game.preset.clone();
    if args.entrants.len() < 2 {
        return Err(CliError::new(
            "a tournament needs at least two --entrant; add another",
        ));
    }
    if args.episodes == 0 || args.episodes > MAX_EPISODES {
        return Err(CliError::new(format!(
            "--episodes must be between 1 and {MAX_EPISODES}, got {}",
            args.episodes
        )));
    }
    let parsed = args
        .entrants
        .iter()
        .map(|s| parse_entrant(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(CliError)?;
    for (k, (name, _)) in parsed.iter().enumerate() {
        if parsed[..k].iter().any(|(n, _)| n == name) {
            return Err(CliError::new(format!(
                "two entrants are named {name:?}; name one with NAME=..."
            )));
        }
    }
    let game = Game::new(spec.clone());
    let prepared = Instant::now();
    let nash = shapley(
        &game,
        crate::solve::SHAPLEY_TOLERANCE,
        crate::solve::SHAPLEY_MAX_SWEEPS,
    );
    // One preparation for the command line and the server: the same entrants and seed
    // train the same policies and give the same figures and standings.
    let mut references: Option<Vec<(String, crate::policy::Policy)>> = None;
    let mut plans: Vec<Plan> = Vec::new();
    for (name, e) in &parsed {
        plans.push(match e {
            EntrantArg::Reference(label) => Plan::Fixed(reference_pair(
                &game,
                &nash,
                label,
                preset_name.as_deref(),
                &mut references,
            )?),
            EntrantArg::Train(learner, iterations) => {
                let n = iterations.unwrap_or(args.train_iterations);
                if n == 0 || n > crate::app::AppConfig::default().max_training_iterations {
                    return Err(CliError::new(format!(
                        "entrant {name}: iterations must be between 1 and {}",
                        crate::app::AppConfig::default().max_training_iterations
                    )));
                }
                Plan::Learner {
                    learner: learner.clone(),
                    iterations: n,
                    opponent: None,
                }
            }
            EntrantArg::Files(d, i) => Plan::Fixed([
                load_policy(Path::new(d), &spec, Role::Defender)?.table,
                load_policy(Path::new(i), &spec, Role::Invader)?.table,
            ]),
        });
    }
    let ready = prepare(&game, &nash, &plans, args.seed, &|| false).map_err(|e| match e {
        PrepareError::Learner(k, why) => CliError::new(format!("entrant {}: {why}", parsed[k].0)),
        PrepareError::Cancelled => CliError::new("the preparation was cancelled"),
    })?;
    let mut tables: Vec<[PolicyTable; 2]> = Vec::new();
    let mut infos: Vec<EntrantInfo> = Vec::new();
    for (((name, _), plan), ready) in parsed.iter().zip(plans).zip(ready) {
        tables.push(match (plan, ready.trained) {
            (Plan::Fixed(pair), _) => pair,
            (_, Some([d, i])) => [d.table, i.table],
            (_, None) => unreachable!("a learner entrant is trained"),
        });
        infos.push(EntrantInfo {
            name: name.clone(),
            exploitability: ready
                .exploitability
                .map(|[d, i]| [Some(d), Some(i)])
                .unwrap_or([None, None]),
        });
    }
    let threshold = nash_threshold(&game, &nash);
    let preparation = prepared.elapsed();

    let started = Instant::now();
    let schedule = round_robin(tables.len());
    let results: Vec<(crate::tournament::Pairing, PairingResult)> = schedule
        .iter()
        .map(|p| {
            let r = play_pairing(
                &game,
                &tables[p.defender][0],
                &tables[p.invader][1],
                args.episodes,
                pairing_seed(args.seed, p.index),
                None,
            );
            (*p, r)
        })
        .collect();
    let played = started.elapsed();
    let table = standings(&infos, &results, threshold);
    let total = u64::from(args.episodes) * schedule.len() as u64;
    if args.json {
        println!(
            "{}",
            json!({
                "game": game_label,
                "spec": spec.to_json(),
                "entrants": infos.iter().map(|e| &e.name).collect::<Vec<_>>(),
                "episodes": args.episodes,
                "seed": args.seed,
                "pairings": schedule.len(),
                "total_episodes": total,
                "nash_distance": threshold,
                "play_seconds": played.as_secs_f64(),
                "preparation_seconds": preparation.as_secs_f64(),
                "standings": table,
            })
        );
        return Ok(());
    }
    println!(
        "{game_label}: {} entrants, {} pairings x {} episodes = {total} episodes played in {:.2} ms ({:.3} s to prepare: solving, training, exploitability)",
        tables.len(),
        schedule.len(),
        args.episodes,
        played.as_secs_f64() * 1e3,
        preparation.as_secs_f64()
    );
    println!(
        "a defender wins an episode that ends farther than {threshold:.3}, the mean distance of Nash play"
    );
    println!("{RATING_NOTE}\n");
    print_role("defender", &table.defender);
    print_role("invader", &table.invader);
    print_pairwise(&table);
    Ok(())
}

/// A reference pair by label: nash and random directly, the trained ones as the server
/// builds its reference policies (all three learners are trained on first use).
fn reference_pair(
    game: &Game,
    nash: &NashSolution,
    label: &str,
    preset_name: Option<&str>,
    cache: &mut Option<Vec<(String, crate::policy::Policy)>>,
) -> Result<[PolicyTable; 2], CliError> {
    match label {
        "nash" => {
            return Ok([
                nash.policy(Role::Defender).clone(),
                nash.policy(Role::Invader).clone(),
            ]);
        }
        "random" => {
            return Ok([
                PolicyTable::uniform(game, Role::Defender),
                PolicyTable::uniform(game, Role::Invader),
            ]);
        }
        _ => {}
    }
    let Some(preset_name) = preset_name else {
        return Err(CliError::new(format!(
            "the reference {label} exists for presets only; use NAME=train:{label} for this game"
        )));
    };
    let refs = cache.get_or_insert_with(|| crate::app::reference_policies(preset_name, |_| {}));
    let find = |role: Role| {
        let name = format!("{preset_name}/{role}/{label}");
        refs.iter()
            .find(|(n, _)| *n == name)
            .map(|(_, p)| p.table.clone())
            .ok_or_else(|| CliError::new(format!("no reference policy {name}")))
    };
    Ok([find(Role::Defender)?, find(Role::Invader)?])
}

/// Why a table's order and its ratings may disagree.
pub const RATING_NOTE: &str = "rows are ordered by mean distance; the rating (Bradley-Terry) \
     counts wins against that line, not distances, so the two orders may differ";

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".into(), |x| format!("{x:.digits$}"))
}

fn print_role(role: &str, rows: &[Standing]) {
    println!(
        "{:<16} {:>8} {:>9} {:>17} {:>8} {:>8} {:>7} {:>15} {:>14}",
        role,
        "episodes",
        "mean dist",
        "95% interval",
        "capture",
        "invasion",
        "trunc",
        "rating (se)",
        "exploitability"
    );
    for s in rows {
        let ci = s
            .ci95
            .map_or_else(|| "-".into(), |[lo, hi]| format!("[{lo:.3}, {hi:.3}]"));
        let rating = match (s.rating, s.rating_se) {
            (Some(r), Some(se)) => format!("{r:+.2} ({se:.2})"),
            _ => "-".into(),
        };
        println!(
            "{:<16} {:>8} {:>9} {:>17} {:>8} {:>8} {:>7} {:>15} {:>14}",
            s.name,
            s.episodes,
            fmt(s.mean_distance, 3),
            ci,
            fmt(s.capture_rate, 3),
            fmt(s.invasion_rate, 3),
            fmt(s.truncation_rate, 3),
            rating,
            fmt(s.exploitability, 4),
        );
    }
    println!();
}

fn print_pairwise(t: &Standings) {
    println!("mean distance by pairing (row defends, column invades)");
    let names = &t.pairwise.entrants;
    print!("{:<16}", "");
    for n in names {
        print!(" {:>10}", truncate(n));
    }
    println!();
    for (d, row) in t.pairwise.mean_distance.iter().enumerate() {
        print!("{:<16}", names[d]);
        for v in row {
            print!(" {:>10}", fmt(*v, 3));
        }
        println!();
    }
}

fn truncate(s: &str) -> String {
    s.chars().take(10).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entrant_specs() {
        assert_eq!(
            parse_entrant("nash").unwrap(),
            ("nash".into(), EntrantArg::Reference("nash".into()))
        );
        assert_eq!(parse_entrant("mq=minimax-q").unwrap().0, "mq");
        let (n, e) = parse_entrant("w=train:wolf-phc:exploration=0.05@5000").unwrap();
        assert_eq!(n, "w");
        match e {
            EntrantArg::Train(s, Some(5000)) => assert_eq!(s.algorithm.name(), "wolf-phc"),
            other => panic!("{other:?}"),
        }
        assert_eq!(parse_entrant("train:minimax-q").unwrap().0, "minimax-q");
        assert!(matches!(
            parse_entrant("x=files:a.json,b.json").unwrap().1,
            EntrantArg::Files(..)
        ));
        for bad in [
            "bogus",
            "x=train:nope",
            "x=train:minimax-q@many",
            "x=files:a.json",
            "bad name=nash",
            "=nash",
        ] {
            assert!(parse_entrant(bad).is_err(), "{bad}");
        }
    }
}
