//! The game core, the training loops and the exact solver on paper-6x6.
//!
//! `cargo bench --bench core`; figures in BENCHMARKS.md.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use territory::game::{Game, Role, preset};
use territory::learn::{LearnerSpec, TrainConfig, build_learner, train};
use territory::rng::{below, seeded};
use territory::solve::shapley;

fn random_play(c: &mut Criterion) {
    let game = Game::new(preset("paper-6x6").unwrap());
    let (ni, nd) = (
        game.num_actions(Role::Invader),
        game.num_actions(Role::Defender),
    );
    let start = game.start_state().unwrap();
    const STEPS: u64 = 1_000_000;
    let mut g = c.benchmark_group("game");
    g.throughput(Throughput::Elements(STEPS));
    g.bench_function("random_play_6x6_1M_steps", |b| {
        let mut rng = seeded(1);
        b.iter(|| {
            let mut s = start;
            let mut ends = 0u32;
            for _ in 0..STEPS {
                let step = game.step(s, below(&mut rng, ni), below(&mut rng, nd));
                if step.outcome.kind.is_done() {
                    ends += 1;
                    s = start;
                } else {
                    s = step.state;
                }
            }
            black_box(ends)
        })
    });
    g.finish();
}

/// Self-play of every learner with its defaults, from the preset's start
/// (`self_play_6x6`) and from random starts (`self_play_6x6_random_starts`, the setting of
/// the learning-efficiency experiment). The model-based baseline's planning is part of
/// its time.
fn self_play(c: &mut Criterion) {
    let game = Game::new(preset("paper-6x6").unwrap());
    let mut g = c.benchmark_group("train");
    g.sample_size(10);
    let learners = [
        ("minimax-q", 1_000_000u64),
        ("minimax-q:constants=paper", 1_000_000),
        ("wolf-phc", 4_000_000),
        ("q-learning", 4_000_000),
        ("nash-q", 1_000_000),
        ("smooth-fp", 1_000_000),
        ("model-based", 1_000_000),
    ];
    for (group, random_starts) in [
        ("self_play_6x6", false),
        ("self_play_6x6_random_starts", true),
    ] {
        for (algo, iterations) in learners {
            g.throughput(Throughput::Elements(iterations));
            g.bench_with_input(BenchmarkId::new(group, algo), &algo, |b, algo| {
                let spec: LearnerSpec = algo.parse().unwrap();
                b.iter(|| {
                    let mut d = build_learner(&game, Role::Defender, &spec, None).unwrap();
                    let mut i = build_learner(&game, Role::Invader, &spec, None).unwrap();
                    let config = TrainConfig {
                        iterations,
                        seed: 1,
                        random_starts,
                        eval_every: 0,
                        eval_episodes: 0,
                        ..TrainConfig::default()
                    };
                    black_box(train(&game, &mut d, &mut i, &config, &mut |_, _| {}))
                })
            });
        }
    }
    g.finish();
}

fn solve(c: &mut Criterion) {
    let game = Game::new(preset("paper-6x6").unwrap());
    let mut g = c.benchmark_group("solve");
    g.bench_function("shapley_6x6_1e-9", |b| {
        b.iter(|| black_box(shapley(&game, 1e-9, 100_000).sweeps))
    });
    let two = Game::new(preset("paper-2x2").unwrap());
    g.bench_function("shapley_2x2_1e-9", |b| {
        b.iter(|| black_box(shapley(&two, 1e-9, 100_000).sweeps))
    });
    g.finish();
}

criterion_group!(benches, random_play, self_play, solve);
criterion_main!(benches);
