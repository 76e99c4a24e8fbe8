//! Independent Q-learning: Q(s, a) over the player's own actions, epsilon-greedy play,
//! the opponent treated as part of the environment. Its policy is greedy, hence pure: in
//! a state whose equilibrium is mixed it cannot be at Nash, whatever the budget.

use serde::{Deserialize, Serialize};

use super::{Learner, Schedule, Transition, effective_horizon, greedy, visit_rate};
use crate::game::{Game, Role, StateId};
use crate::rng::{TerritoryRng, below, unit_f64};

/// Q-learning's parameters: the same exploration and learning-rate schedules as
/// Minimax-Q (per visited (state, action) by default; the paper's global decay as
/// `schedule = "global"`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QLearningParams {
    /// Probability of a uniformly random action instead of the greedy one.
    pub exploration: f64,
    /// How the learning rate changes.
    pub schedule: Schedule,
    /// `H` of the per-visit rate (0: the game's `1 / (1 - gamma)`).
    pub horizon: f64,
    /// The first learning rate (`global` schedule).
    pub alpha: f64,
    /// The learning rate reached after `decay_updates` updates (`global` schedule).
    pub alpha_final: f64,
    /// Updates over which alpha decays from `alpha` to `alpha_final` (`global` schedule).
    pub decay_updates: u64,
    /// Initial Q(s, a).
    pub initial_q: f64,
}

impl Default for QLearningParams {
    fn default() -> Self {
        let m = super::MinimaxQParams::default();
        QLearningParams {
            exploration: m.exploration,
            schedule: m.schedule,
            horizon: m.horizon,
            alpha: m.alpha,
            alpha_final: m.alpha_final,
            decay_updates: m.decay_updates,
            initial_q: m.initial_q,
        }
    }
}

impl QLearningParams {
    fn as_minimax(&self) -> super::MinimaxQParams {
        super::MinimaxQParams {
            exploration: self.exploration,
            schedule: self.schedule,
            horizon: self.horizon,
            alpha: self.alpha,
            alpha_final: self.alpha_final,
            decay_updates: self.decay_updates,
            initial_q: self.initial_q,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), String> {
        self.as_minimax().validate()
    }
}

/// An independent Q-learner.
#[derive(Clone, Debug)]
pub struct QLearning {
    role: Role,
    params: QLearningParams,
    gamma: f64,
    own: usize,
    q: Vec<f64>,
    /// Updates of each entry of `q` (per-visit schedule only; empty otherwise).
    visits: Vec<u32>,
    horizon: f64,
    alpha: f64,
    decay: f64,
    updates: u64,
}

impl QLearning {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: QLearningParams) -> QLearning {
        let own = game.num_actions(role);
        let gamma = game.spec().discount();
        QLearning {
            role,
            gamma,
            own,
            q: vec![params.initial_q; game.num_states() * own],
            visits: match params.schedule {
                Schedule::Visits => vec![0; game.num_states() * own],
                Schedule::Global => Vec::new(),
            },
            horizon: effective_horizon(params.horizon, gamma),
            alpha: params.alpha,
            decay: params.as_minimax().decay(),
            updates: 0,
            params,
        }
    }

    fn q(&self, s: usize) -> &[f64] {
        &self.q[s * self.own..(s + 1) * self.own]
    }
}

impl Learner for QLearning {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        "q-learning"
    }
    fn parameters(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.params).expect("params serialise");
        match self.params.schedule {
            Schedule::Global => v["decay"] = self.decay.into(),
            Schedule::Visits => v["horizon"] = self.horizon.into(),
        }
        v
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        if unit_f64(rng) < self.params.exploration {
            return below(rng, self.own);
        }
        // Greedy, ties broken uniformly.
        let q = self.q(s as usize);
        let best = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let ties = q.iter().filter(|&&v| v == best).count();
        let mut pick = if ties > 1 { below(rng, ties) } else { 0 };
        for (a, &v) in q.iter().enumerate() {
            if v == best {
                if pick == 0 {
                    return a;
                }
                pick -= 1;
            }
        }
        unreachable!("the maximum is in the slice")
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        let target = t.reward
            + if t.done {
                0.0
            } else {
                self.gamma
                    * self
                        .q(t.next as usize)
                        .iter()
                        .copied()
                        .fold(f64::NEG_INFINITY, f64::max)
            };
        let entry = t.state as usize * self.own + t.action;
        let alpha = match self.params.schedule {
            Schedule::Visits => {
                let n = &mut self.visits[entry];
                *n = n.saturating_add(1);
                visit_rate(self.horizon, *n)
            }
            Schedule::Global => {
                let a = self.alpha;
                self.alpha *= self.decay;
                a
            }
        };
        let q = &mut self.q[entry];
        *q += alpha * (target - *q);
        self.updates += 1;
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        greedy(self.q(s as usize), out);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
