//! The paper's experiments (PAPER.md): run them on several seeds, put every result beside
//! the paper's value and the exact one, and write curves (CSV), figures (SVG, PNG) and
//! `report.md`.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

mod efficiency;

use super::curve_csv;
use super::plot::{Chart, Series};
use crate::game::{Action, Game, Role, preset};
use crate::learn::{
    Algorithm, CurvePoint, Learner, LearnerSpec, TrainConfig, build_learner, constants, train,
};
use crate::policy::PolicyTable;
use crate::solve::{
    NashSolution, SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, best_response, evaluate_exact,
    exploitability, exploitability_both, shapley,
};

/// Iteration budgets and test schedule of one reproduction.
#[derive(Clone, Debug)]
pub struct Budgets {
    /// Iterations of each 2x2 run.
    pub two: u64,
    /// Iterations of each 6x6 Minimax-Q run.
    pub six_minimax: u64,
    /// Iterations of each 6x6 WoLF-PHC run.
    pub six_wolf: u64,
    /// Seeds (the first is "the fixed seed" of the figures).
    pub seeds: Vec<u64>,
    /// Tests per run.
    pub tests: u64,
    /// Episodes per test.
    pub episodes: u32,
    /// Iterations of each run of the learning-efficiency experiment (every learner,
    /// self-play from random starts).
    pub efficiency: u64,
    /// Seeds of the learning-efficiency experiment.
    pub efficiency_seeds: Vec<u64>,
}

impl Budgets {
    /// `--quick`: every claim still shows, in well under a minute.
    pub fn quick() -> Budgets {
        Budgets {
            two: 200_000,
            six_minimax: 1_000_000,
            six_wolf: 5_000_000,
            seeds: vec![1, 2, 3],
            tests: 40,
            episodes: 500,
            efficiency: 500_000,
            efficiency_seeds: vec![1, 2, 3],
        }
    }
    /// The default: every curve has flattened.
    pub fn full() -> Budgets {
        Budgets {
            two: 1_000_000,
            six_minimax: 4_000_000,
            six_wolf: 40_000_000,
            seeds: vec![1, 2, 3, 4, 5],
            tests: 100,
            episodes: 1000,
            efficiency: 50_000_000,
            efficiency_seeds: vec![1, 2, 3, 4, 5],
        }
    }
}

/// The paper's experiments run the paper's learners with the paper's schedules: Minimax-Q
/// with Littman's global decay (`minimax-q:constants=paper`), WoLF-PHC with the named set
/// `reproduction` (OpenSpiel's form with larger steps and less exploration, so that the
/// 6x6 policies settle within the budget). Both live in `learn::constants`.
fn minimax_spec() -> LearnerSpec {
    constants::minimax_q_paper()
}

fn wolf_spec() -> LearnerSpec {
    constants::wolf_reproduction()
}

/// One finished training run.
struct Run {
    seed: u64,
    curve: Vec<CurvePoint>,
    defender: PolicyTable,
    invader: PolicyTable,
    seconds: f64,
}

/// The runs of one experiment over every seed.
struct Experiment {
    id: &'static str,
    preset: &'static str,
    defender: String,
    invader: String,
    iterations: u64,
    runs: Vec<Run>,
}

fn run_experiment(
    id: &'static str,
    preset_name: &'static str,
    defender: &LearnerSpec,
    invader: &LearnerSpec,
    iterations: u64,
    budgets: &Budgets,
    nash: &NashSolution,
) -> Result<Experiment, String> {
    let game = Game::new(preset(preset_name).expect("a preset"));
    let mut runs = Vec::new();
    for &seed in &budgets.seeds {
        let mut d = build_learner(&game, Role::Defender, defender, Some(nash))
            .map_err(|e| e.to_string())?;
        let mut i =
            build_learner(&game, Role::Invader, invader, Some(nash)).map_err(|e| e.to_string())?;
        let config = TrainConfig {
            iterations,
            seed,
            random_starts: false,
            eval_every: (iterations / budgets.tests).max(1),
            eval_at: Vec::new(),
            eval_episodes: budgets.episodes,
            learn_max_steps: None,
            exact: true,
        };
        let started = Instant::now();
        let run = train(&game, &mut d, &mut i, &config, &mut |_, _| {});
        runs.push(Run {
            seed,
            curve: run.curve,
            defender: d.policy_table(&game),
            invader: i.policy_table(&game),
            seconds: started.elapsed().as_secs_f64(),
        });
    }
    let name = |s: &LearnerSpec| s.algorithm.name().to_string();
    Ok(Experiment {
        id,
        preset: preset_name,
        defender: name(defender),
        invader: name(invader),
        iterations,
        runs,
    })
}

/// The first test after the start from which every later test satisfies `ok` (the test at
/// iteration 0 is left out: the uniform start policy is already Nash in the 2x2 game).
fn settled_at(curve: &[CurvePoint], ok: impl Fn(&CurvePoint) -> bool) -> Option<u64> {
    let mut at = None;
    for p in curve.iter().filter(|p| p.iteration > 0) {
        if ok(p) {
            at.get_or_insert(p.iteration);
        } else {
            at = None;
        }
    }
    at
}

fn spread(xs: &[f64]) -> String {
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{lo:.3} to {hi:.3}")
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        (xs[n / 2 - 1] + xs[n / 2]) / 2.0
    }
}

fn settle_text(ts: &[Option<u64>]) -> String {
    ts.iter()
        .map(|t| t.map(|t| t.to_string()).unwrap_or_else(|| "never".into()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Median settling iteration (never = infinity).
fn settle_median(ts: &[Option<u64>]) -> f64 {
    median(
        ts.iter()
            .map(|t| t.map(|t| t as f64).unwrap_or(f64::INFINITY))
            .collect(),
    )
}

struct Row {
    id: String,
    claim: String,
    paper: String,
    exact: String,
    ours: String,
    seeds: String,
    pass: bool,
}

/// Runs every experiment and writes its outputs under `out`.
pub fn run(quick: bool, out: &Path) -> Result<(), String> {
    let budgets = if quick {
        Budgets::quick()
    } else {
        Budgets::full()
    };
    let started = Instant::now();
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let g2 = Game::new(preset("paper-2x2").expect("preset"));
    let g6 = Game::new(preset("paper-6x6").expect("preset"));
    let nash2 = shapley(&g2, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS);
    let nash6 = shapley(&g6, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS);
    let (mq, wolf) = (minimax_spec(), wolf_spec());
    let fixed = LearnerSpec::new(Algorithm::FixedRight08);
    let random = LearnerSpec::new(Algorithm::Random);
    let b = &budgets;
    let a1 = run_experiment("A1", "paper-2x2", &mq, &mq, b.two, b, &nash2)?;
    let a2 = run_experiment("A2", "paper-2x2", &wolf, &wolf, b.two, b, &nash2)?;
    let a3m = run_experiment("A3-minimax-q", "paper-2x2", &mq, &fixed, b.two, b, &nash2)?;
    let a3w = run_experiment("A3-wolf-phc", "paper-2x2", &wolf, &fixed, b.two, b, &nash2)?;
    let b1 = run_experiment("B1", "paper-6x6", &mq, &mq, b.six_minimax, b, &nash6)?;
    let b2 = run_experiment("B2", "paper-6x6", &wolf, &wolf, b.six_wolf, b, &nash6)?;
    let b3m = run_experiment(
        "B3-minimax-q",
        "paper-6x6",
        &mq,
        &random,
        b.six_minimax,
        b,
        &nash6,
    )?;
    let b3w = run_experiment(
        "B3-wolf-phc",
        "paper-6x6",
        &wolf,
        &random,
        b.six_wolf,
        b,
        &nash6,
    )?;
    let all = [&a1, &a2, &a3m, &a3w, &b1, &b2, &b3m, &b3w];

    for e in all {
        let game = if e.preset == "paper-2x2" { &g2 } else { &g6 };
        for r in &e.runs {
            let path = out.join(format!("{}-seed{}.csv", e.id, r.seed));
            std::fs::write(&path, curve_csv(game, &r.curve))
                .map_err(|err| format!("cannot write {}: {err}", path.display()))?;
        }
    }

    let s1 = g2.start_state().expect("fixed start");
    let up = g2.action_index(Role::Defender, Action::Up).expect("up");
    let down = g2.action_index(Role::Invader, Action::Down).expect("down");
    let near_half = |p: &CurvePoint| {
        (p.defender_start[up] - 0.5).abs() <= 0.05 && (p.invader_start[down] - 0.5).abs() <= 0.05
    };
    let mut rows = Vec::new();

    // A1, A2: self-play on 2x2 converges to 0.5 / 0.5 at s1.
    let settle_a: Vec<Vec<Option<u64>>> = [&a1, &a2]
        .iter()
        .map(|e| {
            e.runs
                .iter()
                .map(|r| settled_at(&r.curve, near_half))
                .collect()
        })
        .collect();
    for (k, e) in [&a1, &a2].into_iter().enumerate() {
        let ups: Vec<f64> = e.runs.iter().map(|r| r.defender.probs(s1)[up]).collect();
        let downs: Vec<f64> = e.runs.iter().map(|r| r.invader.probs(s1)[down]).collect();
        let ok = ups.iter().chain(&downs).all(|p| (p - 0.5).abs() <= 0.05);
        let slower = k == 0 || settle_median(&settle_a[1]) >= settle_median(&settle_a[0]);
        rows.push(Row {
            id: e.id.into(),
            claim: if k == 0 {
                "2x2 Minimax-Q self-play: both policies at s1 converge to Nash".into()
            } else {
                "2x2 WoLF-PHC self-play: converges to the same Nash policy, more slowly than Minimax-Q".into()
            },
            paper: "D up/left 0.5/0.5, I down/right 0.5/0.5".into(),
            exact: format!("{:.3} / {:.3}", nash2.defender.probs(s1)[up], nash2.invader.probs(s1)[down]),
            ours: format!("D P(up) {:.3}, I P(down) {:.3}; within 0.05 from iteration {}", ups[0], downs[0], settle_text(&settle_a[k][..1])),
            seeds: format!("P(up) {}; P(down) {}; settled at {}", spread(&ups), spread(&downs), settle_text(&settle_a[k])),
            pass: ok && slower,
        });
    }

    // A3: against the fixed invader, WoLF-PHC reaches the best response and Minimax-Q does not.
    let fixed_table = crate::learn::fixed_right_08(&g2)?;
    let br2 = best_response(&g2, &nash2.model, &fixed_table, SHAPLEY_TOLERANCE);
    let ups_m: Vec<f64> = a3m.runs.iter().map(|r| r.defender.probs(s1)[up]).collect();
    let ups_w: Vec<f64> = a3w.runs.iter().map(|r| r.defender.probs(s1)[up]).collect();
    let value_vs_fixed = |t: &PolicyTable| evaluate_exact(&g2, t, &fixed_table).defender_return;
    rows.push(Row {
        id: "A3".into(),
        claim: "2x2 vs fixed invader (right 0.8): Minimax-Q stays at its Nash policy, WoLF-PHC learns the best response".into(),
        paper: "Minimax-Q: not the best response; WoLF-PHC: up with probability 1".into(),
        exact: format!("best response: up {:.0}, value {:.3} (Nash policy {:.3})", br2.policy.probs(s1)[up], br2.start_value, value_vs_fixed(&nash2.defender)),
        ours: format!(
            "Minimax-Q P(up) {:.3} (value {:.3}); WoLF-PHC P(up) {:.3} (value {:.3})",
            ups_m[0], value_vs_fixed(&a3m.runs[0].defender), ups_w[0], value_vs_fixed(&a3w.runs[0].defender)
        ),
        seeds: format!("Minimax-Q P(up) {}; WoLF-PHC P(up) {}", spread(&ups_m), spread(&ups_w)),
        pass: ups_m.iter().all(|p| (p - 0.5).abs() <= 0.1) && ups_w.iter().all(|&p| p > 0.95),
    });

    // B1, B2: 6x6 self-play: the average terminal distance converges to 2.
    let exact_pair = |r: &Run| evaluate_exact(&g6, &r.defender, &r.invader).mean_distance;
    let settle_b: Vec<Vec<Option<u64>>> = [&b1, &b2]
        .iter()
        .map(|e| {
            e.runs
                .iter()
                .map(|r| settled_at(&r.curve, |p| (p.mean_distance - 2.0).abs() <= 0.3))
                .collect()
        })
        .collect();
    let v6 = evaluate_exact(&g6, &nash6.defender, &nash6.invader).mean_distance;
    for (k, e) in [&b1, &b2].into_iter().enumerate() {
        let d: Vec<f64> = e.runs.iter().map(exact_pair).collect();
        let slower = k == 0 || settle_median(&settle_b[1]) >= settle_median(&settle_b[0]);
        rows.push(Row {
            id: e.id.into(),
            claim: if k == 0 {
                "6x6 Minimax-Q self-play: average terminal distance converges to the worst case"
                    .into()
            } else {
                "6x6 WoLF-PHC self-play: also converges to 2, more slowly".into()
            },
            paper: "2".into(),
            exact: format!("{v6:.3} (V* = {:.5})", nash6.start_value(&g6)),
            ours: format!(
                "{:.3} exact ({:.3} in the last test); within 0.3 from iteration {}",
                d[0],
                e.runs[0]
                    .curve
                    .last()
                    .map(|p| p.mean_distance)
                    .unwrap_or(f64::NAN),
                settle_text(&settle_b[k][..1])
            ),
            seeds: format!("{}; settled at {}", spread(&d), settle_text(&settle_b[k])),
            pass: d.iter().all(|x| (x - 2.0).abs() <= 0.3) && slower,
        });
    }

    // B3: against a uniformly random invader, WoLF-PHC captures further out than Minimax-Q.
    let random6 = PolicyTable::uniform(&g6, Role::Invader);
    let br6 = best_response(&g6, &nash6.model, &random6, SHAPLEY_TOLERANCE);
    let br6_distance = evaluate_exact(&g6, &br6.policy, &random6).mean_distance;
    let nash_vs_random = evaluate_exact(&g6, &nash6.defender, &random6).mean_distance;
    let vs_random = |r: &Run| evaluate_exact(&g6, &r.defender, &random6).mean_distance;
    let dm: Vec<f64> = b3m.runs.iter().map(vs_random).collect();
    let dw: Vec<f64> = b3w.runs.iter().map(vs_random).collect();
    rows.push(Row {
        id: "B3".into(),
        claim: "6x6 vs random invader: WoLF-PHC's defender captures further from the territory than Minimax-Q's".into(),
        paper: "Minimax-Q about d.9 (digit lost), WoLF-PHC higher".into(),
        exact: format!("best response {br6_distance:.3}; our Nash defender {nash_vs_random:.3} (Nash defenders range about 5.7 to 6.59)"),
        ours: format!("Minimax-Q {:.3}, WoLF-PHC {:.3} ({:.1}% of the best response)", dm[0], dw[0], 100.0 * dw[0] / br6_distance),
        seeds: format!("Minimax-Q {}; WoLF-PHC {}", spread(&dm), spread(&dw)),
        pass: dm.iter().zip(&dw).all(|(m, w)| w > m),
    });

    // C: cross-play of the self-play-trained policies (B1 vs B2, seed by seed).
    let cross: Vec<(f64, f64)> = b1
        .runs
        .iter()
        .zip(&b2.runs)
        .map(|(m, w)| {
            (
                evaluate_exact(&g6, &m.defender, &w.invader).mean_distance,
                evaluate_exact(&g6, &w.defender, &m.invader).mean_distance,
            )
        })
        .collect();
    rows.push(Row {
        id: "C".into(),
        claim: "Minimax-Q-trained against WoLF-PHC-trained policies (6x6)".into(),
        paper: "compared after learning (no number survived)".into(),
        exact: format!("Nash vs Nash {v6:.3}"),
        ours: format!(
            "Minimax-Q defender vs WoLF invader {:.3}; WoLF defender vs Minimax-Q invader {:.3}",
            cross[0].0, cross[0].1
        ),
        seeds: format!(
            "{}; {}",
            spread(&cross.iter().map(|c| c.0).collect::<Vec<_>>()),
            spread(&cross.iter().map(|c| c.1).collect::<Vec<_>>())
        ),
        pass: true,
    });

    write_figures(
        out,
        &g2,
        [&a1, &a2, &a3m, &a3w],
        [&b1, &b2, &b3m, &b3w],
        v6,
        br6_distance,
    )?;

    // Exploitability of every learned policy.
    let mut expl = String::new();
    for e in all {
        let (game, nash) = if e.preset == "paper-2x2" {
            (&g2, &nash2)
        } else {
            (&g6, &nash6)
        };
        for (role, alg) in [(Role::Defender, &e.defender), (Role::Invader, &e.invader)] {
            if !alg.parse::<Algorithm>().is_ok_and(|a| a.learns()) {
                continue;
            }
            let (xs, all): (Vec<f64>, Vec<f64>) = e
                .runs
                .iter()
                .map(|r| {
                    exploitability_both(
                        game,
                        nash,
                        if role == Role::Defender {
                            &r.defender
                        } else {
                            &r.invader
                        },
                        SHAPLEY_TOLERANCE,
                    )
                })
                .unzip();
            let _ = writeln!(
                expl,
                "| {} | {} | {} | {:.4} | {} | {:.4} | {} |",
                e.id,
                role,
                alg,
                xs[0],
                spread(&xs),
                all[0],
                spread(&all)
            );
        }
    }
    let nash_expl = [(&g2, &nash2, "paper-2x2"), (&g6, &nash6, "paper-6x6")]
        .iter()
        .map(|(g, n, name)| {
            format!(
                "{name}: defender {:.1e}, invader {:.1e}",
                exploitability(g, n, &n.defender, SHAPLEY_TOLERANCE),
                exploitability(g, n, &n.invader, SHAPLEY_TOLERANCE)
            )
        })
        .collect::<Vec<_>>()
        .join("; ");

    let efficiency_md = efficiency::run(&g6, &nash6, b.efficiency, &b.efficiency_seeds, out)?;

    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Reproduction of Lu & Schwartz (ACC 2010), guarding a territory\n"
    );
    let _ = writeln!(
        md,
        "Produced by `territory reproduce{}` in {:.1} s. Seeds {:?} (the first is the fixed seed of the figures and of the \"ours\" column; the seeds column gives the spread over all of them).\n",
        if quick { " --quick" } else { "" },
        started.elapsed().as_secs_f64(),
        budgets.seeds
    );
    let _ = writeln!(
        md,
        "| # | claim | paper | exact | ours (seed {}) | all seeds | claim holds |",
        budgets.seeds[0]
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for r in &rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.id,
            r.claim,
            r.paper,
            r.exact,
            r.ours,
            r.seeds,
            if r.pass { "pass" } else { "FAIL" }
        );
    }
    let _ = writeln!(
        md,
        "\nConvergence criteria: A rows, both start-state probabilities within 0.05 of 0.5 at the end of every run (\"settled\" = the first test from which every later test is within 0.05); A3, Minimax-Q's P(up) within 0.1 of 0.5 and WoLF-PHC's above 0.95 on every seed; B1/B2, exact mean terminal distance of the final policy pair within 0.3 of 2 on every seed (settled: tests within 0.3); \"more slowly\" compares the median settling iteration. Exact numbers come from Shapley value iteration to 1e-10, best responses by value iteration, and distances from the exact Markov chain of the policy pair (capped at 200 moves).\n"
    );
    let _ = writeln!(md, "## Exploitability of the learned policies\n");
    let _ = writeln!(
        md,
        "How much a best responder gains over the game value at the start, and averaged over every valid start of the grid (discounted defender reward; 0 = Nash). These runs learn from the preset's start, as the paper's do: states off their path stay untrained, which the figure over every start shows. Nash policies from the solver: {nash_expl}.\n"
    );
    let _ = writeln!(
        md,
        "| experiment | role | algorithm | seed {0} | all seeds | seed {0}, over every start | all seeds, over every start |\n|---|---|---|---|---|---|---|",
        budgets.seeds[0]
    );
    md += &expl;
    let _ = writeln!(md, "\n## Budgets and parameters\n");
    let _ = writeln!(
        md,
        "- Iterations per run: 2x2 {}; 6x6 Minimax-Q {}; 6x6 WoLF-PHC {}. A test every 1/{} of a run, {} episodes from the start with frozen policies, capped at 200 moves.",
        budgets.two, budgets.six_minimax, budgets.six_wolf, budgets.tests, budgets.episodes
    );
    let show = |s: &LearnerSpec| {
        let g = Game::new(preset("paper-6x6").expect("preset"));
        build_learner(&g, Role::Defender, s, Some(&nash6))
            .map(|l| l.parameters().to_string())
            .unwrap_or_default()
    };
    let _ = writeln!(md, "- Minimax-Q (the paper's): `{}`", show(&mq));
    let _ = writeln!(
        md,
        "- WoLF-PHC (rates `1/(c + t/d)`, t = visits of the state): `{}`",
        show(&wolf)
    );
    let _ = writeln!(
        md,
        "- Time per run (seed {}): {}",
        budgets.seeds[0],
        all.iter()
            .map(|e| format!("{} {:.2} s", e.id, e.runs[0].seconds))
            .collect::<Vec<_>>()
            .join(", ")
    );
    md += &efficiency_md;
    let _ = writeln!(md, "\n## Figures\n");
    for f in ["A1", "A2", "A3-minimax-q", "A3-wolf-phc"] {
        let _ = writeln!(
            md,
            "- `{f}-policy.svg` / `.png`: policy at s1 against iterations"
        );
    }
    for f in ["B1", "B2", "B3-minimax-q", "B3-wolf-phc"] {
        let _ = writeln!(
            md,
            "- `{f}-distance.svg` / `.png`: average terminal distance in tests against iterations, every seed"
        );
    }
    let _ = writeln!(
        md,
        "- `efficiency.svg` / `.png`: NashConv over every start against iterations, every learner (median of the seeds; both axes log10)"
    );
    let path = out.join("report.md");
    std::fs::write(&path, &md).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let failed: Vec<&str> = rows
        .iter()
        .filter(|r| !r.pass)
        .map(|r| r.id.as_str())
        .collect();
    println!(
        "reproduced {} experiments in {:.1} s: {}; wrote {}",
        rows.len(),
        started.elapsed().as_secs_f64(),
        if failed.is_empty() {
            "every claim holds".to_string()
        } else {
            format!("claims FAILED: {}", failed.join(", "))
        },
        path.display()
    );
    Ok(())
}

pub(super) fn save(out: &Path, name: &str, chart: &Chart) -> Result<(), String> {
    let svg = out.join(format!("{name}.svg"));
    std::fs::write(&svg, chart.to_svg())
        .map_err(|e| format!("cannot write {}: {e}", svg.display()))?;
    let png = out.join(format!("{name}.png"));
    std::fs::write(&png, chart.to_png()).map_err(|e| format!("cannot write {}: {e}", png.display()))
}

fn write_figures(
    out: &Path,
    g2: &Game,
    two: [&Experiment; 4],
    six: [&Experiment; 4],
    nash_distance: f64,
    br_distance: f64,
) -> Result<(), String> {
    for e in two {
        let run = &e.runs[0];
        let mut chart = Chart::new(
            format!(
                "{}: {} (defender) vs {} (invader), policy at s1, seed {}",
                e.id, e.defender, e.invader, run.seed
            ),
            "iterations",
            "probability",
        );
        chart.y_range = Some((0.0, 1.0));
        for role in [Role::Defender, Role::Invader] {
            for (k, a) in g2.spec().actions(role).iter().enumerate() {
                let at = |p: &CurvePoint| match role {
                    Role::Defender => p.defender_start[k],
                    Role::Invader => p.invader_start[k],
                };
                let points = run
                    .curve
                    .iter()
                    .map(|p| (p.iteration as f64, at(p)))
                    .collect();
                chart
                    .series
                    .push(Series::new(format!("{role} {}", a.name()), points));
            }
        }
        chart.reference_lines.push((0.5, "Nash 0.5".into()));
        save(out, &format!("{}-policy", e.id), &chart)?;
    }
    for e in six {
        let mut chart = Chart::new(
            format!(
                "{}: {} (defender) vs {} (invader), {} iterations",
                e.id, e.defender, e.invader, e.iterations
            ),
            "iterations",
            "average terminal distance",
        );
        for r in &e.runs {
            chart.series.push(Series::new(
                format!("seed {}", r.seed),
                r.curve
                    .iter()
                    .map(|p| (p.iteration as f64, p.mean_distance))
                    .collect(),
            ));
        }
        if e.invader == "random" {
            chart
                .reference_lines
                .push((br_distance, format!("best response {br_distance:.2}")));
        } else {
            chart
                .reference_lines
                .push((nash_distance, format!("Nash {nash_distance:.0}")));
        }
        save(out, &format!("{}-distance", e.id), &chart)?;
    }
    Ok(())
}
