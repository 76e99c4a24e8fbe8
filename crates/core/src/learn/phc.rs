//! Policy hill-climbing (PHC) and WoLF-PHC (Bowling & Veloso 2002): Q-learning on the
//! player's own actions, with a policy that climbs towards the greedy action by a step
//! delta. WoLF ("win or learn fast") takes the small step `delta_win` while the current
//! policy does better against Q than the average policy, and the larger `delta_lose`
//! otherwise; plain PHC always takes `delta_win`.
//!
//! Every rate has the form `1 / (c + t / d)`, where `t` counts the updates of the state
//! being updated (`clock = "state"`, the default: rarely visited states keep learning) or
//! all of the learner's updates (`clock = "global"`).
//! The policy updated is that of the state the player acted in (the state it leaves).

use serde::{Deserialize, Serialize};

use super::{Learner, Mix, Transition, explore_or_sample};
use crate::game::{Game, Role, StateId};
use crate::rng::TerritoryRng;

/// PHC's and WoLF-PHC's parameters. Defaults (Bowling & Veloso's form, chosen so that
/// self-play converges on both presets and on other grids of the family, see
/// `constants`): alpha = 1/(10 + t/10000), delta_win = 1/(100 + t), delta_lose =
/// 2 delta_win = 1/(50 + t/2), exploration 0.05. OpenSpiel's constants are the named set
/// `openspiel`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhcParams {
    /// Probability of a uniformly random action instead of a draw from pi.
    pub exploration: f64,
    /// `c` of alpha.
    pub alpha_c: f64,
    /// `d` of alpha.
    pub alpha_d: f64,
    /// `c` of delta_win (PHC's only step).
    pub delta_win_c: f64,
    /// `d` of delta_win.
    pub delta_win_d: f64,
    /// `c` of delta_lose (WoLF-PHC only).
    pub delta_lose_c: f64,
    /// `d` of delta_lose.
    pub delta_lose_d: f64,
    /// Initial Q(s, a).
    pub initial_q: f64,
    /// What `t` counts in the rates.
    pub clock: Clock,
}

/// What the `t` of a rate `1 / (c + t / d)` counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// Updates of the state being updated so far.
    State,
    /// All updates of the learner so far.
    Global,
}

impl Default for PhcParams {
    fn default() -> Self {
        PhcParams {
            exploration: 0.05,
            alpha_c: 10.0,
            alpha_d: 10_000.0,
            delta_win_c: 100.0,
            delta_win_d: 1.0,
            delta_lose_c: 50.0,
            delta_lose_d: 2.0,
            initial_q: 0.0,
            clock: Clock::State,
        }
    }
}

impl PhcParams {
    pub(crate) fn validate(&self, wolf: bool) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.exploration) {
            return Err(format!(
                "exploration must be in [0, 1], got {}",
                self.exploration
            ));
        }
        let rates = [
            ("alpha", self.alpha_c, self.alpha_d),
            ("delta_win", self.delta_win_c, self.delta_win_d),
            ("delta_lose", self.delta_lose_c, self.delta_lose_d),
        ];
        for (name, c, d) in rates {
            if !(c >= 1.0 && c.is_finite()) {
                return Err(format!(
                    "{name}_c must be >= 1 (the rate 1/c must be <= 1), got {c}"
                ));
            }
            if !(d > 0.0 && d.is_finite()) {
                return Err(format!("{name}_d must be > 0, got {d}"));
            }
        }
        if wolf && 1.0 / self.delta_lose_c <= 1.0 / self.delta_win_c {
            return Err(format!(
                "WoLF needs delta_lose > delta_win at the start: delta_lose_c ({}) must be smaller than delta_win_c ({})",
                self.delta_lose_c, self.delta_win_c
            ));
        }
        if !self.initial_q.is_finite() {
            return Err("initial_q must be finite".into());
        }
        Ok(())
    }
}

/// A PHC or WoLF-PHC player.
#[derive(Clone, Debug)]
pub struct Phc {
    role: Role,
    params: PhcParams,
    mix: Mix,
    wolf: bool,
    gamma: f64,
    own: usize,
    q: Vec<f64>,
    pi: Vec<f64>,
    avg: Vec<f64>,
    count: Vec<u32>,
    updates: u64,
    /// `1 / d` of alpha, delta_win and delta_lose.
    inv_d: [f64; 3],
}

impl Phc {
    /// A fresh learner; `wolf` selects WoLF-PHC's variable step.
    pub fn new(game: &Game, role: Role, params: PhcParams, wolf: bool) -> Phc {
        let own = game.num_actions(role);
        let n = game.num_states();
        Phc {
            role,
            mix: Mix::new(params.exploration, own),
            wolf,
            gamma: game.spec().discount(),
            own,
            q: vec![params.initial_q; n * own],
            pi: vec![1.0 / own as f64; n * own],
            avg: vec![1.0 / own as f64; n * own],
            count: vec![0; n],
            updates: 0,
            inv_d: [
                1.0 / params.alpha_d,
                1.0 / params.delta_win_d,
                1.0 / params.delta_lose_d,
            ],
            params,
        }
    }

    /// One update with `N` own actions (fixed-size arrays: no bounds checks, unrolled loops).
    #[inline(always)]
    fn update<const N: usize>(&mut self, t: &Transition) {
        let p = &self.params;
        let s = t.state as usize;
        let tt = match p.clock {
            Clock::State => self.count[s] as f64,
            Clock::Global => self.updates as f64,
        };
        // Three rates 1/(c + t/d) and 1/C(s) from one division (the loop is bound by
        // divisions otherwise).
        let [ia, iw, il] = self.inv_d;
        let den_alpha = p.alpha_c + tt * ia;
        let den_win = p.delta_win_c + tt * iw;
        let den_lose = p.delta_lose_c + tt * il;
        let den_count = (self.count[s] + 1) as f64;
        let (ab, wl) = (den_alpha * den_count, den_win * den_lose);
        let r = 1.0 / (ab * wl);
        let alpha = r * wl * den_count;
        let inv_c = r * wl * den_alpha;
        let delta_win = r * ab * den_lose;
        let delta_lose = r * ab * den_win;
        self.count[s] += 1;
        self.updates += 1;

        // Q-learning on the player's own actions.
        let next_max = if t.done {
            0.0
        } else {
            let next: &[f64; N] = self.q[t.next as usize * N..][..N]
                .try_into()
                .expect("N actions");
            next.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        };
        let target = t.reward + self.gamma * next_max;
        let q: &mut [f64; N] = (&mut self.q[s * N..][..N]).try_into().expect("N actions");
        q[t.action] += alpha * (target - q[t.action]);
        let pi: &mut [f64; N] = (&mut self.pi[s * N..][..N]).try_into().expect("N actions");
        let avg: &mut [f64; N] = (&mut self.avg[s * N..][..N]).try_into().expect("N actions");

        // The average policy, and WoLF's comparison of it with the current one against Q.
        let (mut cur, mut mean) = (0.0, 0.0);
        for a in 0..N {
            avg[a] += (pi[a] - avg[a]) * inv_c;
            cur += pi[a] * q[a];
            mean += avg[a] * q[a];
        }
        let delta = if !self.wolf || cur > mean {
            delta_win
        } else {
            delta_lose
        };

        // Climb: every non-greedy action gives up min(pi(a), delta / (|A| - 1)); the
        // greedy actions (all ties) share what was given up.
        if N > 1 {
            let best = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let step = delta * (1.0 / (N - 1) as f64);
            let mut moved = 0.0;
            let mut winners = 0u32;
            for a in 0..N {
                if q[a] == best {
                    winners += 1;
                } else {
                    let d = pi[a].min(step);
                    pi[a] -= d;
                    moved += d;
                }
            }
            if (winners as usize) < N {
                let share = if winners == 1 {
                    moved
                } else {
                    moved / winners as f64
                };
                for a in 0..N {
                    if q[a] == best {
                        pi[a] += share;
                    }
                }
            }
        }
    }

    /// The average policy at `s` (WoLF's yardstick; for PHC, tracked the same way).
    pub fn average_probs(&self, s: StateId) -> &[f64] {
        &self.avg[s as usize * self.own..(s as usize + 1) * self.own]
    }
}

impl Learner for Phc {
    fn role(&self) -> Role {
        self.role
    }
    fn algorithm(&self) -> &str {
        if self.wolf { "wolf-phc" } else { "phc" }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::to_value(&self.params).expect("params serialise")
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        let base = s as usize * self.own;
        explore_or_sample(rng, self.mix, &self.pi[base..base + self.own])
    }
    #[inline]
    fn observe(&mut self, t: &Transition) {
        match self.own {
            1 => self.update::<1>(t),
            2 => self.update::<2>(t),
            3 => self.update::<3>(t),
            4 => self.update::<4>(t),
            5 => self.update::<5>(t),
            n => unreachable!("a role has 1 to 5 actions, not {n}"),
        }
    }
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        let base = s as usize * self.own;
        out.copy_from_slice(&self.pi[base..base + self.own]);
    }
    fn updates(&self) -> u64 {
        self.updates
    }
}
