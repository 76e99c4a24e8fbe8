//! An in-process tournament: 8 entrants on paper-6x6, 1,000 episodes per pairing and role
//! (56 pairings, 56,000 episodes), the play only (the entrants' policies are built before).
//!
//! `cargo bench --bench tournament`; figures in BENCHMARKS.md.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use territory::game::{Game, Role, preset};
use territory::policy::PolicyTable;
use territory::tournament::{pairing_seed, play_pairing, round_robin};

fn tournament(c: &mut Criterion) {
    let game = Game::new(preset("paper-6x6").unwrap());
    // The server's reference policies (nash, random, minimax-q, wolf-phc, q-learning) and
    // three mixtures of them: eight entrants with a policy for each role.
    let refs = territory::app::reference_policies("paper-6x6", |_| {});
    let table = |role: Role, label: &str| -> PolicyTable {
        refs.iter()
            .find(|(n, _)| *n == format!("paper-6x6/{role}/{label}"))
            .map(|(_, p)| p.table.clone())
            .expect("a reference policy")
    };
    let labels = ["nash", "random", "minimax-q", "wolf-phc", "q-learning"];
    let mut entrants: Vec<[PolicyTable; 2]> = labels
        .iter()
        .map(|l| [table(Role::Defender, l), table(Role::Invader, l)])
        .collect();
    for (d, i) in [
        ("nash", "random"),
        ("random", "nash"),
        ("minimax-q", "wolf-phc"),
    ] {
        entrants.push([table(Role::Defender, d), table(Role::Invader, i)]);
    }
    let schedule = round_robin(entrants.len());
    assert_eq!(schedule.len(), 56);
    const EPISODES: u32 = 1_000;
    let mut g = c.benchmark_group("tournament");
    g.sample_size(20);
    g.throughput(Throughput::Elements(
        schedule.len() as u64 * u64::from(EPISODES),
    ));
    g.bench_function("paper_6x6_8_entrants_56000_episodes", |b| {
        b.iter(|| {
            let mut episodes = 0;
            for p in &schedule {
                let r = play_pairing(
                    &game,
                    &entrants[p.defender][0],
                    &entrants[p.invader][1],
                    EPISODES,
                    pairing_seed(1, p.index),
                    None,
                );
                episodes += r.episodes;
            }
            black_box(episodes)
        })
    });
    g.finish();
}

criterion_group!(benches, tournament);
criterion_main!(benches);
