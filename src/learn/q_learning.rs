//! Independent Q-learning: Q(s, a) over the player's own actions, epsilon-greedy play,
//! the opponent treated as part of the environment.

use serde::{Deserialize, Serialize};

use super::{Learner, Transition, greedy};
use crate::game::{Game, Role, StateId};
use crate::rng::{TerritoryRng, below, unit_f64};

/// Q-learning's parameters: the same exploration and learning-rate schedule as Minimax-Q.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QLearningParams {
    /// Probability of a uniformly random action instead of the greedy one.
    pub exploration: f64,
    /// The first learning rate.
    pub alpha: f64,
    /// The learning rate reached after `decay_updates` updates (geometric decay).
    pub alpha_final: f64,
    /// Updates over which alpha decays from `alpha` to `alpha_final`.
    pub decay_updates: u64,
    /// Initial Q(s, a).
    pub initial_q: f64,
}

impl Default for QLearningParams {
    fn default() -> Self {
        QLearningParams {
            exploration: 0.2,
            alpha: 1.0,
            alpha_final: 0.01,
            decay_updates: 1_000_000,
            initial_q: 0.0,
        }
    }
}

impl QLearningParams {
    fn as_minimax(&self) -> super::MinimaxQParams {
        super::MinimaxQParams {
            exploration: self.exploration,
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
    alpha: f64,
    decay: f64,
    updates: u64,
}

impl QLearning {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: QLearningParams) -> QLearning {
        let own = game.num_actions(role);
        QLearning {
            role,
            gamma: game.spec().discount(),
            own,
            q: vec![params.initial_q; game.num_states() * own],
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
        v["decay"] = self.decay.into();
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
        let q = &mut self.q[t.state as usize * self.own + t.action];
        *q += self.alpha * (target - *q);
        self.alpha *= self.decay;
        self.updates += 1;
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        greedy(self.q(s as usize), out);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
