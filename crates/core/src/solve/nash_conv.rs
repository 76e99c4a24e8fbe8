//! Exploitability of a policy pair in both roles, from the game's start and over every
//! start (the uniform distribution over valid starts that a random-start game draws
//! from), and NashConv, their sum: the yardstick of the learning curves.

use super::model::{Model, TERMINAL};
use super::response::best_response;
use super::shapley::NashSolution;
use crate::game::{Game, Role, Start, StateId};
use crate::policy::PolicyTable;

/// Each role's exploitability at one start distribution (discounted defender reward).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoleGaps {
    /// What a best-responding invader gains against the defender policy over the game value.
    pub defender: f64,
    /// What a best-responding defender gains against the invader policy over the game value.
    pub invader: f64,
}

impl RoleGaps {
    /// NashConv: the sum of both roles' exploitability.
    pub fn nash_conv(&self) -> f64 {
        self.defender + self.invader
    }

    /// The exploitability of `role`.
    pub fn of(&self, role: Role) -> f64 {
        match role {
            Role::Defender => self.defender,
            Role::Invader => self.invader,
        }
    }
}

/// Exploitability of both roles from the game's own start and over every valid start.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairGaps {
    /// From the game's start distribution (its fixed start, or every start when random).
    pub from_start: RoleGaps,
    /// Averaged over every valid start, each equally likely.
    pub all_starts: RoleGaps,
}

/// Every valid start of `game`'s grid when both players start at random: the states a
/// random-start training run draws from, each equally likely.
pub fn all_starts(game: &Game) -> Vec<StateId> {
    match game
        .spec()
        .clone()
        .with_starts(Start::Random, Start::Random)
    {
        Ok(spec) => Game::new(spec).start_states(),
        Err(_) => game.live_states().collect(),
    }
}

/// Mean of per-ordinal `values` over `starts`.
fn mean_over(model: &Model, values: &[f64], starts: &[StateId]) -> f64 {
    if starts.is_empty() {
        return 0.0;
    }
    let total: f64 = starts
        .iter()
        .map(|&s| match model.ordinal[s as usize] {
            TERMINAL => 0.0,
            k => values[k as usize],
        })
        .sum();
    total / starts.len() as f64
}

/// Computes the exploitability of one policy of `role` at both start distributions from
/// the best response's values: `starts` is the game's own start list, `every` the list of
/// all valid starts.
fn gaps_of(
    game: &Game,
    nash: &NashSolution,
    policy: &PolicyTable,
    starts: &[StateId],
    every: &[StateId],
    tolerance: f64,
) -> (f64, f64) {
    let br = best_response(game, &nash.model, policy, tolerance);
    let gap = |list: &[StateId]| {
        let v_star = mean_over(&nash.model, &nash.values, list);
        let v_br = mean_over(&nash.model, &br.values, list);
        match policy.role() {
            Role::Defender => v_star - v_br,
            Role::Invader => v_br - v_star,
        }
    };
    (gap(starts), gap(every))
}

/// The exploitability of one policy from the game's start and over every valid start.
pub fn exploitability_both(
    game: &Game,
    nash: &NashSolution,
    policy: &PolicyTable,
    tolerance: f64,
) -> (f64, f64) {
    let every = all_starts(game);
    gaps_of(game, nash, policy, &game.start_states(), &every, tolerance)
}

/// Both roles' exploitability, from the start and over every start, by two best
/// responses (one per role) to `tolerance`.
pub fn pair_gaps(
    game: &Game,
    nash: &NashSolution,
    defender: &PolicyTable,
    invader: &PolicyTable,
    tolerance: f64,
) -> PairGaps {
    let starts = game.start_states();
    let every = all_starts(game);
    pair_gaps_at(game, nash, defender, invader, &starts, &every, tolerance)
}

/// [`pair_gaps`] with both start lists given (the training loop computes them once).
pub fn pair_gaps_at(
    game: &Game,
    nash: &NashSolution,
    defender: &PolicyTable,
    invader: &PolicyTable,
    starts: &[StateId],
    every: &[StateId],
    tolerance: f64,
) -> PairGaps {
    let (d_start, d_all) = gaps_of(game, nash, defender, starts, every, tolerance);
    let (i_start, i_all) = gaps_of(game, nash, invader, starts, every, tolerance);
    PairGaps {
        from_start: RoleGaps {
            defender: d_start,
            invader: i_start,
        },
        all_starts: RoleGaps {
            defender: d_all,
            invader: i_all,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::preset;
    use crate::solve::{evaluate_exact, exploitability, shapley};

    fn solved(name: &str) -> (Game, NashSolution) {
        let g = Game::new(preset(name).unwrap());
        let nash = shapley(&g, 1e-12, 100_000);
        (g, nash)
    }

    #[test]
    fn nash_policies_have_no_gap_anywhere_and_uniform_ones_do() {
        for name in ["paper-2x2", "paper-6x6"] {
            let (g, nash) = solved(name);
            let gaps = pair_gaps(&g, &nash, &nash.defender, &nash.invader, 1e-12);
            for x in [gaps.from_start, gaps.all_starts] {
                assert!(
                    x.defender.abs() < 1e-9 && x.invader.abs() < 1e-9,
                    "{name}: {x:?}"
                );
            }
            let u = |r| PolicyTable::uniform(&g, r);
            let gaps = pair_gaps(&g, &nash, &u(Role::Defender), &u(Role::Invader), 1e-12);
            assert!(gaps.all_starts.nash_conv() > 0.5, "{name}: {gaps:?}");
        }
    }

    /// From the start, the figures are `exploitability`'s; over every start, they are
    /// what `exploitability` gives on the same grid with random starts (the definition).
    #[test]
    fn both_figures_agree_with_exploitability_on_the_two_start_distributions() {
        let (g, nash) = solved("paper-6x6");
        let random = Game::new(
            g.spec()
                .clone()
                .with_starts(Start::Random, Start::Random)
                .unwrap(),
        );
        let nash_r = shapley(&random, 1e-12, 100_000);
        let u = PolicyTable::uniform(&g, Role::Invader);
        for table in [
            u,
            nash.defender.clone(),
            PolicyTable::uniform(&g, Role::Defender),
        ] {
            let (start, all) = exploitability_both(&g, &nash, &table, 1e-12);
            assert!((start - exploitability(&g, &nash, &table, 1e-12)).abs() < 1e-9);
            assert!((all - exploitability(&random, &nash_r, &table, 1e-12)).abs() < 1e-9);
        }
        // Every live state is a valid random start, each once.
        assert_eq!(all_starts(&g).len(), g.live_states().count());
        assert_eq!(all_starts(&g), random.start_states());
    }

    /// NashConv is the gap between the two best responses; against the value of the pair
    /// itself, the defender's part is what a best-responding invader takes from the
    /// defender's actual return, plus that return's distance from the game value.
    #[test]
    fn nash_conv_is_the_sum_of_the_two_gaps_around_the_pair() {
        let (g, nash) = solved("paper-2x2");
        let d = PolicyTable::uniform(&g, Role::Defender);
        // An invader that always moves right.
        let i = PolicyTable::from_fn(&g, Role::Invader, |_, p| {
            p.fill(0.0);
            p[1] = 1.0;
        });
        let gaps = pair_gaps(&g, &nash, &d, &i, 1e-12);
        let pair = evaluate_exact(&g, &d, &i).defender_return;
        let br_vs_d = best_response(&g, &nash.model, &d, 1e-12).start_value;
        let br_vs_i = best_response(&g, &nash.model, &i, 1e-12).start_value;
        assert!(br_vs_d <= pair + 1e-9 && pair <= br_vs_i + 1e-9);
        assert!((gaps.from_start.nash_conv() - (br_vs_i - br_vs_d)).abs() < 1e-9);
    }
}
