//! The game as an explicit model: every live state with the outcome of every joint action,
//! the form every exact solver here works on.

use crate::game::{Game, Role, StateId};

/// Marks a successor that ends the game.
pub const TERMINAL: u32 = u32::MAX;

/// One joint action's consequence: the live successor (as a live-state ordinal) or
/// [`TERMINAL`], and the defender's reward for the move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Succ {
    /// Ordinal of the next live state, or [`TERMINAL`].
    pub next: u32,
    /// The defender's reward (the invader's is its negation).
    pub reward: f64,
}

/// The live states of a game and their joint transitions. Row = defender action,
/// column = invader action, as in every matrix game of the solver (the defender maximises).
#[derive(Clone, Debug)]
pub struct Model {
    /// State id of each live ordinal.
    pub states: Vec<StateId>,
    /// Live ordinal of each state id, or [`TERMINAL`] for terminal states.
    pub ordinal: Vec<u32>,
    /// Defender actions.
    pub rows: usize,
    /// Invader actions.
    pub cols: usize,
    /// `succ[k * rows * cols + d * cols + i]`.
    pub succ: Vec<Succ>,
    /// Discount factor.
    pub gamma: f64,
}

impl Model {
    /// Enumerates the live states of `game` and their transitions.
    pub fn new(game: &Game) -> Model {
        let states: Vec<StateId> = game.live_states().collect();
        let mut ordinal = vec![TERMINAL; game.num_states()];
        for (k, &s) in states.iter().enumerate() {
            ordinal[s as usize] = k as u32;
        }
        let rows = game.num_actions(Role::Defender);
        let cols = game.num_actions(Role::Invader);
        let mut succ = Vec::with_capacity(states.len() * rows * cols);
        for &s in &states {
            for d in 0..rows {
                for i in 0..cols {
                    let step = game.step(s, i, d);
                    let next = if step.outcome.kind.is_done() {
                        TERMINAL
                    } else {
                        ordinal[step.state as usize]
                    };
                    succ.push(Succ {
                        next,
                        reward: step.outcome.defender_reward,
                    });
                }
            }
        }
        Model {
            states,
            ordinal,
            rows,
            cols,
            succ,
            gamma: game.spec().discount(),
        }
    }

    /// Number of live states.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the game has no live state at all.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The transitions of live ordinal `k`.
    #[inline]
    pub fn row_block(&self, k: usize) -> &[Succ] {
        let n = self.rows * self.cols;
        &self.succ[k * n..(k + 1) * n]
    }

    /// Writes the one-step matrix `M[d][i] = r + gamma * V(next)` of live ordinal `k` into `out`.
    #[inline]
    pub fn matrix(&self, k: usize, values: &[f64], out: &mut [f64]) {
        for (m, s) in out.iter_mut().zip(self.row_block(k)) {
            *m = s.reward
                + if s.next == TERMINAL {
                    0.0
                } else {
                    self.gamma * values[s.next as usize]
                };
        }
    }

    /// Mean of `values` over the start states of `game` (terminal starts count 0; there
    /// are none in a valid game).
    pub fn start_value(&self, game: &Game, values: &[f64]) -> f64 {
        let starts = game.start_states();
        let total: f64 = starts
            .iter()
            .map(|&s| match self.ordinal[s as usize] {
                TERMINAL => 0.0,
                k => values[k as usize],
            })
            .sum();
        total / starts.len() as f64
    }
}
