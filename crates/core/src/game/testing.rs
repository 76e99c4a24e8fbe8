//! Test helpers shared by the tests of every floor: random valid game specs.

use proptest::prelude::*;

use super::{Action, Capture, GameSpec, Start};
use crate::rng::{below, seeded};

/// Random valid specs up to `max_side` x `max_side`: random territory, random starts,
/// either capture region, and any non-empty action sets.
pub(crate) fn arb_spec(max_side: u32) -> impl Strategy<Value = GameSpec> {
    (
        1..=max_side,
        1..=max_side,
        any::<u64>(),
        any::<bool>(),
        1usize..32,
        1usize..32,
    )
        .prop_filter_map("no valid start", |(w, h, seed, same_cell, ia, da)| {
            let mut rng = seeded(seed);
            let t = [
                below(&mut rng, w as usize) as u32,
                below(&mut rng, h as usize) as u32,
            ];
            let pick = |mask: usize| -> Vec<Action> {
                Action::ALL
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| mask >> k & 1 == 1)
                    .map(|(_, a)| *a)
                    .collect()
            };
            GameSpec::builder(w, h, t, Start::Random, Start::Random)
                .capture(if same_cell {
                    Capture::SameCell
                } else {
                    Capture::Neighbourhood
                })
                .invader_actions(&pick(ia))
                .defender_actions(&pick(da))
                .build()
                .ok()
        })
}
