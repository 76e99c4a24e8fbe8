//! The model-based baseline: certainty-equivalence planning on the transition table
//! estimated from the learner's own samples, with R-max's optimism about joint actions it
//! has never seen (Brafman & Tennenholtz, "R-max: a general polynomial time algorithm
//! for near-optimal reinforcement learning", JMLR 2002, written for zero-sum stochastic
//! games).
//!
//! Every observed (state, action, opponent action) keeps its visit count, its mean
//! reward and the counts of its successors. Q(s, a, o) is `mean reward + gamma * sum of
//! successor frequency * V(successor)`, and a joint action never seen is worth the
//! player's best return (optimism: it goes and looks). After each sample the state it
//! came from is re-solved (its sampled joint action recomputed from the model, one
//! matrix game, as Minimax-Q does), and whenever the number of samples has grown by a
//! factor `replan` since the last time, Shapley's value
//! iteration runs on the whole estimated model (Gauss-Seidel sweeps from the current
//! values, to `1e-9` or `plan_sweeps` sweeps). Planning is part of its cost: it is
//! counted in its iterations per second like any other update.
//!
//! It shows how far the model-free learners are from what the same kind of samples can
//! give: it uses every sample forever, at the price of memory for the table and time for
//! the sweeps.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::{Learner, Mix, Transition, explore_or_sample, initial_solution, value_bounds};
use crate::game::{Game, Role, StateId};
use crate::rng::TerritoryRng;
use crate::solve::matrix::SmallSolution;
use crate::solve::warm::{resolve_entry, solve_warm};

/// Marks a successor that ends the game.
const END: u32 = u32::MAX;

/// The model-based baseline's parameters. Defaults: exploration 0.2 (as Minimax-Q),
/// optimism on, a full plan whenever the samples have doubled (from 1000 on).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelBasedParams {
    /// Probability of a uniformly random action instead of a draw from its policy.
    pub exploration: f64,
    /// Whether a joint action never seen is worth the player's best return (R-max);
    /// otherwise it is worth 0.
    pub optimistic: bool,
    /// Plan again once the samples have grown by this factor since the last plan.
    pub replan: f64,
    /// ... and by at least this many samples.
    pub replan_min: u64,
    /// At most this many sweeps per plan.
    pub plan_sweeps: u32,
}

impl Default for ModelBasedParams {
    fn default() -> Self {
        ModelBasedParams {
            exploration: 0.2,
            optimistic: true,
            replan: 2.0,
            replan_min: 1000,
            plan_sweeps: 100,
        }
    }
}

impl ModelBasedParams {
    pub(crate) fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.exploration) {
            return Err(format!(
                "exploration must be in [0, 1], got {}",
                self.exploration
            ));
        }
        if !(self.replan > 1.0 && self.replan.is_finite()) {
            return Err(format!("replan must be > 1, got {}", self.replan));
        }
        if self.replan_min == 0 {
            return Err("replan_min must be at least 1".into());
        }
        if self.plan_sweeps == 0 {
            return Err("plan_sweeps must be at least 1".into());
        }
        Ok(())
    }
}

/// The model-based player.
#[derive(Clone, Debug)]
pub struct ModelBased {
    role: Role,
    params: ModelBasedParams,
    mix: Mix,
    gamma: f64,
    own: usize,
    opp: usize,
    /// What a joint action never seen is worth.
    unseen: f64,
    /// Samples of each joint action, `count[(s * own + a) * opp + o]`.
    count: Vec<u32>,
    /// Their summed rewards.
    reward: Vec<f64>,
    /// The first successor seen (or [`END`]) and how often it came.
    first: Vec<u32>,
    first_count: Vec<u32>,
    /// Whether a joint action has had more than one successor (then `others` has the rest).
    branching: Vec<bool>,
    /// Other successors, for the joint actions that have more than one.
    others: HashMap<usize, Vec<(u32, u32)>>,
    /// Q of every joint action as last computed from the model.
    q: Vec<f64>,
    /// The solution of each state's matrix game on the model: V(s) and its policy.
    sol: Vec<SmallSolution>,
    /// States it has a sample from.
    seen: Vec<StateId>,
    seen_mark: Vec<bool>,
    updates: u64,
    planned_at: u64,
    sweeps: u64,
}

impl ModelBased {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: ModelBasedParams) -> ModelBased {
        let own = game.num_actions(role);
        let opp = game.num_actions(role.other());
        let n = game.num_states();
        let unseen = if params.optimistic {
            value_bounds(game, role).1
        } else {
            0.0
        };
        ModelBased {
            role,
            mix: Mix::new(params.exploration, own),
            gamma: game.spec().discount(),
            own,
            opp,
            unseen,
            count: vec![0; n * own * opp],
            reward: vec![0.0; n * own * opp],
            first: vec![END; n * own * opp],
            first_count: vec![0; n * own * opp],
            branching: vec![false; n * own * opp],
            others: HashMap::new(),
            q: vec![unseen; n * own * opp],
            sol: vec![initial_solution(unseen, own, opp); n],
            seen: Vec::new(),
            seen_mark: vec![false; n],
            updates: 0,
            planned_at: 0,
            sweeps: 0,
            params,
        }
    }

    /// Sweeps of value iteration run so far.
    pub fn sweeps(&self) -> u64 {
        self.sweeps
    }

    /// Q of one joint action from the estimated model and the current values.
    #[inline]
    fn model_q(&self, entry: usize) -> f64 {
        let n = self.count[entry];
        if n == 0 {
            return self.unseen;
        }
        let value = |s: u32| {
            if s == END {
                0.0
            } else {
                self.sol[s as usize].value
            }
        };
        let mut next = self.first_count[entry] as f64 * value(self.first[entry]);
        if self.branching[entry]
            && let Some(list) = self.others.get(&entry)
        {
            next += list.iter().map(|&(s, c)| c as f64 * value(s)).sum::<f64>();
        }
        (self.reward[entry] + self.gamma * next) / n as f64
    }

    /// Recomputes every joint action of state `s` from the model and re-solves it;
    /// returns how much V(s) moved.
    fn backup(&mut self, s: usize) -> f64 {
        let n = self.own * self.opp;
        let mut changed = false;
        for k in s * n..(s + 1) * n {
            let q = self.model_q(k);
            changed |= q != self.q[k];
            self.q[k] = q;
        }
        if !changed {
            return 0.0;
        }
        let sol = solve_warm(
            &self.q[s * n..(s + 1) * n],
            self.own,
            self.opp,
            &self.sol[s],
        );
        let moved = (sol.value - self.sol[s].value).abs();
        self.sol[s] = sol;
        moved
    }

    /// Value iteration over every state with a sample.
    fn plan(&mut self) {
        for _ in 0..self.params.plan_sweeps {
            self.sweeps += 1;
            let mut residual = 0.0f64;
            for k in 0..self.seen.len() {
                let s = self.seen[k] as usize;
                residual = residual.max(self.backup(s));
            }
            if residual <= 1e-9 {
                break;
            }
        }
    }
}

impl Learner for ModelBased {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        "model-based"
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::to_value(&self.params).expect("params serialise")
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        explore_or_sample(rng, self.mix, &self.sol[s as usize].row[..self.own])
    }
    fn observe(&mut self, t: &Transition) {
        let s = t.state as usize;
        let entry = (s * self.own + t.action) * self.opp + t.opponent;
        let next = if t.done { END } else { t.next };
        self.count[entry] = self.count[entry].saturating_add(1);
        self.reward[entry] += t.reward;
        if self.first_count[entry] == 0 {
            self.first[entry] = next;
            self.first_count[entry] = 1;
        } else if self.first[entry] == next {
            self.first_count[entry] += 1;
        } else {
            self.branching[entry] = true;
            let list = self.others.entry(entry).or_default();
            match list.iter_mut().find(|e| e.0 == next) {
                Some(e) => e.1 += 1,
                None => list.push((next, 1)),
            }
        }
        if !self.seen_mark[s] {
            self.seen_mark[s] = true;
            self.seen.push(t.state);
        }
        // The sampled joint action's Q from the model; the state's game re-solved unless
        // the move cannot change its solution.
        let q = self.model_q(entry);
        let delta = q - self.q[entry];
        self.q[entry] = q;
        let (n, at) = (self.own * self.opp, (t.action, t.opponent));
        let block = &self.q[s * n..(s + 1) * n];
        self.sol[s] = resolve_entry(block, self.own, self.opp, at, delta, &self.sol[s]);
        self.updates += 1;
        let grown = self.updates - self.planned_at;
        if grown >= self.params.replan_min
            && self.updates as f64 >= self.planned_at as f64 * self.params.replan
        {
            self.planned_at = self.updates;
            self.plan();
        }
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        out.copy_from_slice(&self.sol[s as usize].row[..self.own]);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
