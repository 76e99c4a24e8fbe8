//! Matrix-game solvers: the fast exact `solve_small` against the clarabel LP.
//!
//! Each benchmark cycles through 64 fixed random matrices (entries uniform in [-10, 10],
//! like Q-values), so that branch prediction cannot learn one game.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use territory::solve::matrix::{solve_lp, solve_small};

const GAMES: usize = 64;

/// `GAMES` random `rows x cols` matrices, entries uniform in [-10, 10].
fn games(seed: u64, rows: usize, cols: usize) -> Vec<Vec<f64>> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..GAMES)
        .map(|_| {
            (0..rows * cols)
                .map(|_| rng.random_range(-10.0..=10.0))
                .collect()
        })
        .collect()
}

/// Same as [`games`], but only games without a pure saddle point (all go through the
/// closed form or the simplex).
fn mixed_games(seed: u64, rows: usize, cols: usize) -> Vec<Vec<f64>> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut out = Vec::with_capacity(GAMES);
    while out.len() < GAMES {
        let m: Vec<f64> = (0..rows * cols)
            .map(|_| rng.random_range(-10.0..=10.0))
            .collect();
        let s = solve_small(&m, rows, cols);
        let pure = s.row[..rows].contains(&1.0) && s.col[..cols].contains(&1.0);
        if !pure {
            out.push(m);
        }
    }
    out
}

fn bench_small(c: &mut Criterion) {
    let mut group = c.benchmark_group("solve_small");
    for (name, rows, cols, set) in [
        ("2x2", 2, 2, games(1, 2, 2)),
        ("2x2_mixed", 2, 2, mixed_games(2, 2, 2)),
        ("4x4", 4, 4, games(3, 4, 4)),
        ("4x4_mixed", 4, 4, mixed_games(4, 4, 4)),
        ("5x5", 5, 5, games(5, 5, 5)),
        ("5x5_mixed", 5, 5, mixed_games(6, 5, 5)),
    ] {
        group.bench_function(name, |b| {
            let mut k = 0usize;
            b.iter(|| {
                k = (k + 1) % GAMES;
                solve_small(black_box(&set[k]), rows, cols)
            })
        });
    }
    group.finish();
}

fn bench_lp(c: &mut Criterion) {
    let mut group = c.benchmark_group("solve_lp");
    let set = games(3, 4, 4);
    group.bench_function("4x4", |b| {
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) % GAMES;
            solve_lp(black_box(&set[k]), 4, 4).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_small, bench_lp);
criterion_main!(benches);
