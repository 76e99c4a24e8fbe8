//! Optimistic Nash Q-learning (Bai, Jin & Yu, "Near-optimal reinforcement learning with
//! self-play", NeurIPS 2020), adapted to the discounted game and to two players that learn
//! apart (each from its own side, where the paper's single learner computes one
//! equilibrium of both bounds): two joint-action tables per player, an upper bound `Q_up`
//! and a lower bound `Q_low` of its own minimax Q, both updated with the per-visit rate
//! `(H + 1) / (H + n)` towards `r + gamma V(s') +- beta_n`, where `V` is the value of the
//! bound's matrix game and `beta_n = bonus * range / sqrt(n)` is the visit-count bonus
//! (`range`: the spread of the player's possible returns). The bounds start at the
//! player's best and worst return and are clipped there.
//!
//! The player acts by the maximin policy of `Q_up` (optimism: joint actions it has not
//! tried, or tried little, look good, so it goes and tries them), with a little uniform
//! exploration; the policy it shows is the maximin policy of `Q_low` (what it can
//! guarantee from what it has seen). In a zero-sum game both players' optimism drives play
//! towards the joint actions neither knows, which is what the per-state coverage of
//! Minimax-Q, waiting for exploration to stumble on them, lacks.

use serde::{Deserialize, Serialize};

use super::{
    Learner, Mix, Transition, effective_horizon, explore_or_sample, initial_solution, value_bounds,
    visit_rate,
};
use crate::game::{Game, Role, StateId};
use crate::rng::TerritoryRng;
use crate::solve::matrix::{SmallSolution, solve_small};
use crate::solve::warm::{resolve_entry, still_optimal};

/// Optimistic Nash Q-learning's parameters. Defaults: exploration 0.1, bonus 0.01, the
/// game's effective horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NashQParams {
    /// Probability of a uniformly random action instead of a draw from the optimistic policy.
    pub exploration: f64,
    /// `H` of the per-visit rate (0: the game's `1 / (1 - gamma)`).
    pub horizon: f64,
    /// Scale of the visit-count bonus, in units of the player's return range.
    pub bonus: f64,
}

impl Default for NashQParams {
    fn default() -> Self {
        NashQParams {
            exploration: 0.1,
            horizon: 0.0,
            bonus: 0.01,
        }
    }
}

impl NashQParams {
    pub(crate) fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.exploration) {
            return Err(format!(
                "exploration must be in [0, 1], got {}",
                self.exploration
            ));
        }
        if !(self.horizon >= 0.0 && self.horizon.is_finite()) {
            return Err(format!(
                "horizon must be >= 0 (0: the game's 1/(1-gamma)), got {}",
                self.horizon
            ));
        }
        if !(self.bonus >= 0.0 && self.bonus.is_finite()) {
            return Err(format!("bonus must be >= 0, got {}", self.bonus));
        }
        Ok(())
    }
}

/// An optimistic Nash Q-learning player.
#[derive(Clone, Debug)]
pub struct NashQ {
    role: Role,
    params: NashQParams,
    mix: Mix,
    gamma: f64,
    own: usize,
    opp: usize,
    horizon: f64,
    /// `bonus * range`.
    bonus: f64,
    lo: f64,
    hi: f64,
    /// `up[(s * own + a) * opp + o]`, and `low` alike.
    up: Vec<f64>,
    low: Vec<f64>,
    /// The solution of each state's optimistic game: V_up(s) and the policy it acts by.
    sol_up: Vec<SmallSolution>,
    /// The solution of each state's pessimistic game: V_low(s) and the policy it shows;
    /// solved when next needed (`low_stale`), since most are changed again first.
    sol_low: Vec<SmallSolution>,
    low_stale: Vec<bool>,
    visits: Vec<u32>,
    updates: u64,
}

impl NashQ {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: NashQParams) -> NashQ {
        let own = game.num_actions(role);
        let opp = game.num_actions(role.other());
        let n = game.num_states();
        let gamma = game.spec().discount();
        let (lo, hi) = value_bounds(game, role);
        NashQ {
            role,
            mix: Mix::new(params.exploration, own),
            gamma,
            own,
            opp,
            horizon: effective_horizon(params.horizon, gamma),
            bonus: params.bonus * (hi - lo),
            lo,
            hi,
            up: vec![hi; n * own * opp],
            low: vec![lo; n * own * opp],
            sol_up: vec![initial_solution(hi, own, opp); n],
            sol_low: vec![initial_solution(lo, own, opp); n],
            low_stale: vec![false; n],
            visits: vec![0; n * own * opp],
            updates: 0,
            params,
        }
    }

    /// The bounds on the player's value of `s`: (lower, upper).
    pub fn bounds(&self, s: StateId) -> (f64, f64) {
        (
            self.low_solution(s as usize).value,
            self.sol_up[s as usize].value,
        )
    }

    /// The pessimistic game of `s` solved, whether or not its stored solution is current.
    fn low_solution(&self, s: usize) -> SmallSolution {
        let (own, opp) = (self.own, self.opp);
        if self.low_stale[s] {
            solve_small(&self.low[s * own * opp..(s + 1) * own * opp], own, opp)
        } else {
            self.sol_low[s]
        }
    }

    /// V_low(s), solving the pessimistic game of `s` first when it changed.
    #[inline]
    fn low_value(&mut self, s: usize) -> f64 {
        if self.low_stale[s] {
            self.sol_low[s] = self.low_solution(s);
            self.low_stale[s] = false;
        }
        self.sol_low[s].value
    }
}

impl Learner for NashQ {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        "nash-q"
    }
    fn parameters(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.params).expect("params serialise");
        v["horizon"] = self.horizon.into();
        v
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        explore_or_sample(rng, self.mix, &self.sol_up[s as usize].row[..self.own])
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        let (own, opp) = (self.own, self.opp);
        let s = t.state as usize;
        let entry = t.action * opp + t.opponent;
        let n = &mut self.visits[s * own * opp + entry];
        *n = n.saturating_add(1);
        let alpha = visit_rate(self.horizon, *n);
        let beta = self.bonus / (*n as f64).sqrt();
        let (next_up, next_low) = if t.done {
            (0.0, 0.0)
        } else {
            let next = t.next as usize;
            (self.sol_up[next].value, self.low_value(next))
        };
        let span = s * own * opp..(s + 1) * own * opp;
        let up = &mut self.up[span.clone()];
        let at = (t.action, t.opponent);
        let target = t.reward + self.gamma * next_up + beta;
        let old = up[entry];
        up[entry] = (old + alpha * (target - old)).min(self.hi);
        self.sol_up[s] = resolve_entry(up, own, opp, at, up[entry] - old, &self.sol_up[s]);
        let low = &mut self.low[span];
        let target = t.reward + self.gamma * next_low - beta;
        let old = low[entry];
        low[entry] = (old + alpha * (target - old)).max(self.lo);
        // The old solution stands when the move cannot break it (the checks of
        // `resolve_entry`); otherwise the game is solved when next asked for.
        let delta = low[entry] - old;
        let kept = !self.low_stale[s] && still_optimal(low, own, opp, at, delta, &self.sol_low[s]);
        if !kept {
            self.low_stale[s] = true;
        }
        self.updates += 1;
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        out.copy_from_slice(&self.low_solution(s as usize).row[..self.own]);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
