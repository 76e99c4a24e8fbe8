//! Minimax-Q (Littman 1994): Q(s, a, o) over joint actions, V(s) and pi(s) from the
//! matrix game of each state, re-solved after every update.

use serde::{Deserialize, Serialize};

use super::{Learner, Mix, Transition, explore_or_sample};
use crate::game::{Game, Role, StateId};
use crate::rng::TerritoryRng;
use crate::solve::matrix::solve_small;

/// Minimax-Q's parameters; the defaults are the paper's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MinimaxQParams {
    /// Probability of a uniformly random action instead of a draw from pi.
    pub exploration: f64,
    /// The first learning rate.
    pub alpha: f64,
    /// The learning rate reached after `decay_updates` updates (geometric decay).
    pub alpha_final: f64,
    /// Updates over which alpha decays from `alpha` to `alpha_final`.
    pub decay_updates: u64,
    /// Initial Q(s, a, o) and V(s).
    pub initial_q: f64,
}

impl Default for MinimaxQParams {
    fn default() -> Self {
        MinimaxQParams {
            exploration: 0.2,
            alpha: 1.0,
            alpha_final: 0.01,
            decay_updates: 1_000_000,
            initial_q: 0.0,
        }
    }
}

impl MinimaxQParams {
    /// The per-update multiplier of alpha: `(alpha_final / alpha)^(1 / decay_updates)`
    /// (0.9999954 for the defaults).
    pub fn decay(&self) -> f64 {
        (self.alpha_final / self.alpha).powf(1.0 / self.decay_updates as f64)
    }

    pub(crate) fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.exploration) {
            return Err(format!(
                "exploration must be in [0, 1], got {}",
                self.exploration
            ));
        }
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(format!("alpha must be in (0, 1], got {}", self.alpha));
        }
        if !(self.alpha_final > 0.0 && self.alpha_final <= self.alpha) {
            return Err(format!(
                "alpha_final must be in (0, alpha], got {}",
                self.alpha_final
            ));
        }
        if self.decay_updates == 0 {
            return Err("decay_updates must be at least 1".into());
        }
        if !self.initial_q.is_finite() {
            return Err("initial_q must be finite".into());
        }
        Ok(())
    }
}

/// A Minimax-Q player.
#[derive(Clone, Debug)]
pub struct MinimaxQ {
    role: Role,
    params: MinimaxQParams,
    mix: Mix,
    gamma: f64,
    own: usize,
    opp: usize,
    /// `q[(s * own + a) * opp + o]`: the matrix game of state s, row-major.
    q: Vec<f64>,
    v: Vec<f64>,
    /// `pi[s * own + a]`.
    pi: Vec<f64>,
    alpha: f64,
    decay: f64,
    updates: u64,
}

impl MinimaxQ {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: MinimaxQParams) -> MinimaxQ {
        let own = game.num_actions(role);
        let opp = game.num_actions(role.other());
        let n = game.num_states();
        MinimaxQ {
            role,
            mix: Mix::new(params.exploration, own),
            gamma: game.spec().discount(),
            own,
            opp,
            q: vec![params.initial_q; n * own * opp],
            v: vec![params.initial_q; n],
            pi: vec![1.0 / own as f64; n * own],
            alpha: params.alpha,
            decay: params.decay(),
            updates: 0,
            params,
        }
    }

    /// V(s) as learned.
    pub fn value(&self, s: StateId) -> f64 {
        self.v[s as usize]
    }

    /// The current learning rate.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
}

impl Learner for MinimaxQ {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        "minimax-q"
    }
    fn parameters(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.params).expect("params serialise");
        v["decay"] = self.decay.into();
        v
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        let base = s as usize * self.own;
        explore_or_sample(rng, self.mix, &self.pi[base..base + self.own])
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        let (own, opp) = (self.own, self.opp);
        let s = t.state as usize;
        let target = t.reward
            + if t.done {
                0.0
            } else {
                self.gamma * self.v[t.next as usize]
            };
        let block = &mut self.q[s * own * opp..(s + 1) * own * opp];
        let q = &mut block[t.action * opp + t.opponent];
        *q += self.alpha * (target - *q);
        let sol = solve_small(block, own, opp);
        self.v[s] = sol.value;
        self.pi[s * own..(s + 1) * own].copy_from_slice(&sol.row[..own]);
        self.alpha *= self.decay;
        self.updates += 1;
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        let base = s as usize * self.own;
        out.copy_from_slice(&self.pi[base..base + self.own]);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
