//! The experiment "learning efficiency": every learner, default parameters, self-play
//! with random starts on paper-6x6, several seeds; NashConv over every start computed
//! exactly at each test; the iterations each needs to reach NashConv 0.1, 0.05 and 0.01.
//!
//! "Reaches" means the first test after which NashConv stays at or below the threshold to
//! the end of the run. Tests are every 1/20 of the run and, to resolve the early part, on
//! a logarithmic grid of 20 points a decade from 1,000 iterations. A learner not there by
//! the end of the run counts as "> budget". The model-based baseline counts every sample
//! as an iteration and its planning in its time.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use super::save;
use crate::game::{Game, Role};
use crate::learn::{CurvePoint, LearnerSpec, TrainConfig, build_learner, log_grid, train};
use crate::report::curve_csv;
use crate::report::plot::{Chart, Series};
use crate::solve::NashSolution;

/// The learners compared, with their default parameters.
pub const LEARNERS: [&str; 7] = [
    "minimax-q",
    "wolf-phc",
    "phc",
    "q-learning",
    "nash-q",
    "smooth-fp",
    "model-based",
];

/// The thresholds of NashConv over every start.
pub const THRESHOLDS: [f64; 3] = [0.1, 0.05, 0.01];

/// The first test after which `curve` stays at or below `threshold` to its end.
pub fn reaches(curve: &[(u64, f64)], threshold: f64) -> Option<u64> {
    let mut at = None;
    for &(i, x) in curve {
        if x <= threshold {
            at.get_or_insert(i);
        } else {
            at = None;
        }
    }
    at
}

/// The median of a few values (`None` = never, larger than everything).
fn median_reach(xs: &[Option<u64>]) -> Option<u64> {
    let mut v: Vec<u64> = xs.iter().map(|x| x.unwrap_or(u64::MAX)).collect();
    v.sort_unstable();
    let m = v[v.len() / 2];
    (m != u64::MAX).then_some(m)
}

fn show(x: Option<u64>, budget: u64) -> String {
    match x {
        Some(n) if n >= 1_000_000 => format!("{:.2}M", n as f64 / 1e6),
        Some(n) => format!("{:.0}k", n as f64 / 1e3),
        None => format!("> {}", show(Some(budget), budget)),
    }
}

/// One learner's runs.
struct Runs {
    name: &'static str,
    /// `(iteration, NashConv over every start)` per seed.
    curves: Vec<Vec<(u64, f64)>>,
    /// Iterations per second of training alone (no tests), measured on a separate run.
    rate: f64,
}

/// Trains without tests for a while and returns iterations per second.
fn rate(game: &Game, spec: &LearnerSpec, iterations: u64) -> Result<f64, String> {
    let mut d = build_learner(game, Role::Defender, spec, None).map_err(|e| e.to_string())?;
    let mut i = build_learner(game, Role::Invader, spec, None).map_err(|e| e.to_string())?;
    let config = TrainConfig {
        iterations,
        seed: 99,
        random_starts: true,
        eval_episodes: 0,
        ..TrainConfig::default()
    };
    let started = Instant::now();
    train(game, &mut d, &mut i, &config, &mut |_, _| {});
    Ok(iterations as f64 / started.elapsed().as_secs_f64().max(1e-9))
}

/// Runs the experiment on `game` and returns its section of `report.md`; writes every
/// curve as CSV and the figure `efficiency.svg` / `.png` under `out`.
pub fn run(
    game: &Game,
    _nash: &NashSolution,
    budget: u64,
    seeds: &[u64],
    out: &Path,
) -> Result<String, String> {
    let started = Instant::now();
    let mut all = Vec::new();
    for name in LEARNERS {
        let spec: LearnerSpec = name
            .parse()
            .map_err(|e: crate::learn::LearnError| e.to_string())?;
        let mut curves = Vec::new();
        for &seed in seeds {
            let mut d =
                build_learner(game, Role::Defender, &spec, None).map_err(|e| e.to_string())?;
            let mut i =
                build_learner(game, Role::Invader, &spec, None).map_err(|e| e.to_string())?;
            let config = TrainConfig {
                iterations: budget,
                seed,
                random_starts: true,
                eval_every: (budget / 20).max(1),
                eval_at: log_grid(1_000, budget, 20),
                eval_episodes: 100,
                learn_max_steps: None,
                exact: true,
            };
            let run = train(game, &mut d, &mut i, &config, &mut |_, _| {});
            let path = out.join(format!("efficiency-{name}-seed{seed}.csv"));
            std::fs::write(&path, curve_csv(game, &run.curve))
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            curves.push(
                run.curve
                    .iter()
                    .map(|p: &CurvePoint| (p.iteration, p.nash_conv_all_starts.unwrap_or(f64::NAN)))
                    .collect(),
            );
        }
        let rate = rate(game, &spec, budget.min(2_000_000))?;
        all.push(Runs { name, curves, rate });
    }

    // The table.
    let mq = all
        .iter()
        .find(|r| r.name == "minimax-q")
        .expect("minimax-q runs");
    let mq_reach: Vec<Option<u64>> = THRESHOLDS
        .iter()
        .map(|&t| median_reach(&mq.curves.iter().map(|c| reaches(c, t)).collect::<Vec<_>>()))
        .collect();
    let mut md = String::new();
    let _ = writeln!(md, "\n## Learning efficiency\n");
    let _ = writeln!(
        md,
        "Every learner with its default parameters, self-play with random starts on paper-6x6, seeds {seeds:?}, {} iterations a run. NashConv (the sum of both players' exploitability, discounted defender reward) over every start, computed exactly at each test; \"reaches\" = the first test after which it stays at or below the threshold to the end of the run (tests every 1/20 of the run and 20 a decade from 1,000 iterations). Median over the seeds, the spread (min to max) in brackets; \"> {}\" = not there by the end. Iterations per second: training alone, random starts, measured on a separate run of this machine; time to 0.05 = iterations / rate. Ratios: the median iterations of Minimax-Q (per-visit schedule) over the learner's.\n",
        budget,
        show(Some(budget), budget),
    );
    let _ = writeln!(
        md,
        "| learner | to 0.1 | to 0.05 | to 0.01 | NashConv at the end | iterations/s | time to 0.05 | fewer iterations than Minimax-Q to 0.05 |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for r in &all {
        let mut cells = Vec::new();
        let mut medians = Vec::new();
        for &t in &THRESHOLDS {
            let per: Vec<Option<u64>> = r.curves.iter().map(|c| reaches(c, t)).collect();
            let lo = per
                .iter()
                .map(|x| x.unwrap_or(u64::MAX))
                .min()
                .unwrap_or(u64::MAX);
            let hi = per
                .iter()
                .map(|x| x.unwrap_or(u64::MAX))
                .max()
                .unwrap_or(u64::MAX);
            let m = median_reach(&per);
            let wrap = |x: u64| show((x != u64::MAX).then_some(x), budget);
            cells.push(format!(
                "{} ({} to {})",
                show(m, budget),
                wrap(lo),
                wrap(hi)
            ));
            medians.push(m);
        }
        let ends: Vec<f64> = r
            .curves
            .iter()
            .filter_map(|c| c.last().map(|p| p.1))
            .collect();
        let end_lo = ends.iter().copied().fold(f64::INFINITY, f64::min);
        let end_hi = ends.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let time = medians[1]
            .map(|n| format!("{:.2} s", n as f64 / r.rate))
            .unwrap_or_else(|| "-".into());
        let ratio = match (mq_reach[1], medians[1]) {
            (Some(a), Some(b)) => format!("{:.1}x", a as f64 / b as f64),
            (None, Some(_)) => "Minimax-Q not there".into(),
            _ => "-".into(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.4} to {:.4} | {:.2}M | {} | {} |",
            r.name,
            cells[0],
            cells[1],
            cells[2],
            end_lo,
            end_hi,
            r.rate / 1e6,
            time,
            ratio
        );
    }
    let _ = writeln!(
        md,
        "\nThe experiment took {:.0} s. Curves: `efficiency-LEARNER-seedN.csv` (the last two columns are NashConv from the start and over every start).",
        started.elapsed().as_secs_f64()
    );

    // The figure: log10 NashConv (floored at 1e-4) against log10 iterations, the median
    // over the seeds at each test.
    let mut chart = Chart::new(
        format!(
            "Learning efficiency on paper-6x6: self-play, random starts, median of {} seeds",
            seeds.len()
        ),
        "log10 iterations",
        "log10 NashConv over every start",
    );
    for r in &all {
        let points = (0..r.curves[0].len())
            .filter(|&k| r.curves[0][k].0 > 0)
            .map(|k| {
                let mut xs: Vec<f64> = r.curves.iter().map(|c| c[k].1).collect();
                xs.sort_by(|a, b| a.total_cmp(b));
                let m = xs[xs.len() / 2].max(1e-4);
                ((r.curves[0][k].0 as f64).log10(), m.log10())
            })
            .collect();
        chart.series.push(Series::new(r.name, points));
    }
    for t in THRESHOLDS {
        chart
            .reference_lines
            .push((t.log10(), format!("NashConv {t}")));
    }
    save(out, "efficiency", &chart)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaching_means_staying_below_to_the_end() {
        let c = [
            (0, 9.0),
            (10, 0.04),
            (20, 0.2),
            (30, 0.04),
            (40, 0.009),
            (50, 0.01),
        ];
        assert_eq!(reaches(&c, 0.05), Some(30));
        assert_eq!(reaches(&c, 0.01), Some(40));
        assert_eq!(reaches(&c, 0.001), None);
        assert_eq!(median_reach(&[Some(3), None, Some(1)]), Some(3));
        assert_eq!(median_reach(&[None, None, Some(1)]), None);
        assert_eq!(show(None, 50_000_000), "> 50.00M");
        assert_eq!(show(None, 500_000), "> 500k");
        assert_eq!(show(Some(125_893), 1), "126k");
    }
}
