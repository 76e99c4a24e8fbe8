//! Smooth fictitious play over per-state matrix games (after Sayin, Parise & Ozdaglar,
//! "Fictitious play in zero-sum stochastic games", SIAM J. Control Optim. 2022, and
//! Baudin & Laraki, "Smooth fictitious play in stochastic games with perturbed payoffs
//! and unknown transitions", NeurIPS 2022).
//!
//! In every state the player keeps a belief about the opponent's mixed action (its
//! observed actions, averaged) and a joint-action table Q(s, a, o) learned by temporal
//! differences. It plays the smoothed best response to its belief, a softmax of
//! `sum_o Q(s, a, o) belief(o)` at a temperature that falls with the visits of the state,
//! mixed with a little uniform exploration that fades too; the value it bootstraps from is
//! that of its best response to the belief. What it shows is its average play in each
//! state, the quantity fictitious play drives to equilibrium. No linear program is solved.
//!
//! Belief, average and Q forget at the per-visit rate `(H + 1) / (H + n)` rather than
//! `1 / n`: in a stochastic game the continuation values move while they are learned,
//! and play from the first visits, against values that were wrong, should not weigh on the
//! belief forever.

use serde::{Deserialize, Serialize};

use super::{
    Learner, Mix, Transition, effective_horizon, explore_or_sample, value_bounds, visit_rate,
};
use crate::game::{Game, Role, StateId};
use crate::rng::TerritoryRng;
use crate::solve::matrix::MAX_ACTIONS;

/// Smooth fictitious play's parameters. Defaults: temperature 0.1, exploration 0.1
/// fading over 100 visits, the game's effective horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothFpParams {
    /// Softmax temperature at the first visit of a state, in units of the player's
    /// return range; at the `n`-th visit it is `temperature / sqrt(n)`.
    pub temperature: f64,
    /// Probability of a uniformly random action at the first visit of a state; at the
    /// `n`-th it is `exploration * sqrt(fade / (fade + n))`.
    pub exploration: f64,
    /// Visits over which exploration fades (0: it never fades).
    pub fade: f64,
    /// `H` of the per-visit rate (0: the game's `1 / (1 - gamma)`).
    pub horizon: f64,
}

impl Default for SmoothFpParams {
    fn default() -> Self {
        SmoothFpParams {
            temperature: 0.1,
            exploration: 0.1,
            fade: 100.0,
            horizon: 0.0,
        }
    }
}

impl SmoothFpParams {
    pub(crate) fn validate(&self) -> Result<(), String> {
        if !(self.temperature > 0.0 && self.temperature.is_finite()) {
            return Err(format!("temperature must be > 0, got {}", self.temperature));
        }
        if !(0.0..=1.0).contains(&self.exploration) {
            return Err(format!(
                "exploration must be in [0, 1], got {}",
                self.exploration
            ));
        }
        if !(self.fade >= 0.0 && self.fade.is_finite()) {
            return Err(format!("fade must be >= 0, got {}", self.fade));
        }
        if !(self.horizon >= 0.0 && self.horizon.is_finite()) {
            return Err(format!(
                "horizon must be >= 0 (0: the game's 1/(1-gamma)), got {}",
                self.horizon
            ));
        }
        Ok(())
    }
}

/// A smooth fictitious play player.
#[derive(Clone, Debug)]
pub struct SmoothFp {
    role: Role,
    params: SmoothFpParams,
    gamma: f64,
    own: usize,
    opp: usize,
    horizon: f64,
    /// `temperature * range`.
    temperature: f64,
    /// `q[(s * own + a) * opp + o]`.
    q: Vec<f64>,
    visits: Vec<u32>,
    /// The value of the best response to the belief, by state.
    v: Vec<f64>,
    /// `belief[s * opp + o]`.
    belief: Vec<f64>,
    /// The smoothed response it plays, `pi[s * own + a]`.
    pi: Vec<f64>,
    /// Its average play, which it shows.
    avg: Vec<f64>,
    state_visits: Vec<u32>,
    updates: u64,
}

impl SmoothFp {
    /// A fresh learner for `role` in `game`.
    pub fn new(game: &Game, role: Role, params: SmoothFpParams) -> SmoothFp {
        let own = game.num_actions(role);
        let opp = game.num_actions(role.other());
        let n = game.num_states();
        let gamma = game.spec().discount();
        let (lo, hi) = value_bounds(game, role);
        SmoothFp {
            role,
            gamma,
            own,
            opp,
            horizon: effective_horizon(params.horizon, gamma),
            temperature: params.temperature * (hi - lo).max(f64::MIN_POSITIVE),
            q: vec![0.0; n * own * opp],
            visits: vec![0; n * own * opp],
            v: vec![0.0; n],
            belief: vec![1.0 / opp as f64; n * opp],
            pi: vec![1.0 / own as f64; n * own],
            avg: vec![1.0 / own as f64; n * own],
            state_visits: vec![0; n],
            updates: 0,
            params,
        }
    }

    /// The belief about the opponent's mixed action at `s`.
    pub fn belief(&self, s: StateId) -> &[f64] {
        &self.belief[s as usize * self.opp..(s as usize + 1) * self.opp]
    }
}

impl Learner for SmoothFp {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        "smooth-fp"
    }
    fn parameters(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.params).expect("params serialise");
        v["horizon"] = self.horizon.into();
        v
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        let base = s as usize * self.own;
        let p = &self.params;
        let e = if p.fade > 0.0 {
            p.exploration * (p.fade / (p.fade + self.state_visits[s as usize] as f64)).sqrt()
        } else {
            p.exploration
        };
        explore_or_sample(rng, Mix::new(e, self.own), &self.pi[base..base + self.own])
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        let (own, opp) = (self.own, self.opp);
        let s = t.state as usize;
        let entry = (s * own + t.action) * opp + t.opponent;
        let n = &mut self.visits[entry];
        *n = n.saturating_add(1);
        let alpha = visit_rate(self.horizon, *n);
        let target = t.reward
            + if t.done {
                0.0
            } else {
                self.gamma * self.v[t.next as usize]
            };
        self.q[entry] += alpha * (target - self.q[entry]);
        let ns = &mut self.state_visits[s];
        *ns = ns.saturating_add(1);
        let ns = *ns;
        let step = visit_rate(self.horizon, ns);
        let b = &mut self.belief[s * opp..(s + 1) * opp];
        for (o, x) in b.iter_mut().enumerate() {
            let seen = if o == t.opponent { 1.0 } else { 0.0 };
            *x += step * (seen - *x);
        }
        // Each own action's payoff against the belief; the smoothed best response.
        let block = &self.q[s * own * opp..(s + 1) * own * opp];
        let mut u = [0.0f64; MAX_ACTIONS];
        for (a, ua) in u[..own].iter_mut().enumerate() {
            *ua = block[a * opp..(a + 1) * opp]
                .iter()
                .zip(b.iter())
                .map(|(q, p)| q * p)
                .sum();
        }
        let best = u[..own].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let inv_tau = (ns as f64).sqrt() / self.temperature;
        let pi = &mut self.pi[s * own..(s + 1) * own];
        let mut total = 0.0;
        for (p, &ua) in pi.iter_mut().zip(&u[..own]) {
            *p = ((ua - best) * inv_tau).exp();
            total += *p;
        }
        let avg = &mut self.avg[s * own..(s + 1) * own];
        for (p, m) in pi.iter_mut().zip(avg.iter_mut()) {
            *p /= total;
            *m += step * (*p - *m);
        }
        self.v[s] = best;
        self.updates += 1;
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        let base = s as usize * self.own;
        out.copy_from_slice(&self.avg[base..base + self.own]);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
