//! Shapley's value iteration: the value of every live state and both players' Nash
//! policies.

use super::matrix::{MAX_ACTIONS, solve_small};
use super::model::{Model, TERMINAL};
use crate::game::{Game, Role, StateId};
use crate::policy::PolicyTable;

/// The bound on the error of every state value that the product's exact solutions
/// guarantee. The server's solutions, the reference Nash policies, the reproduction and the
/// command line (`evaluate`, `tournament`, and `solve` by default) all solve to it: values
/// exact to far more digits than any report prints, for a handful of sweeps on the presets
/// (paper-6x6 takes 9). Callers that differ, and why: `territory solve --tolerance` lets
/// the user choose the bound, and the solver benchmarks measure a fixed 1e-9 so that their
/// figures stay comparable over time.
pub const SHAPLEY_TOLERANCE: f64 = 1e-10;

/// The most sweeps a solve may take before it stops short of its tolerance (its
/// `residual` then says by how much). One limit serves every caller: the presets stop
/// after a handful of sweeps, so only a custom game with a discount close to 1 comes near
/// it, and such a game needs the room wherever it is solved. The server bounds its work by
/// the number of live states it accepts, not by this limit.
pub const SHAPLEY_MAX_SWEEPS: usize = 1_000_000;

/// The exact solution of a game.
#[derive(Clone, Debug)]
pub struct NashSolution {
    /// The live states and their transitions.
    pub model: Model,
    /// `V*(s)` from the defender's point of view, by live ordinal.
    pub values: Vec<f64>,
    /// The defender's Nash policy in every live state.
    pub defender: PolicyTable,
    /// The invader's Nash policy in every live state.
    pub invader: PolicyTable,
    /// Sweeps over the state space until the stopping rule held.
    pub sweeps: usize,
    /// The largest change of a value in the last sweep.
    pub residual: f64,
    /// The bound on `|V - V*|` that the stopping rule guarantees.
    pub tolerance: f64,
}

impl NashSolution {
    /// `V*` of a state id (0 for terminal states).
    pub fn value(&self, s: StateId) -> f64 {
        match self.model.ordinal[s as usize] {
            TERMINAL => 0.0,
            k => self.values[k as usize],
        }
    }

    /// The mean of `V*` over the game's start states (the value of the game).
    pub fn start_value(&self, game: &Game) -> f64 {
        self.model.start_value(game, &self.values)
    }

    /// The Nash policy of `role`.
    pub fn policy(&self, role: Role) -> &PolicyTable {
        match role {
            Role::Defender => &self.defender,
            Role::Invader => &self.invader,
        }
    }
}

/// Solves `game` by Gauss-Seidel Shapley iteration until `|V - V*|_inf <= tolerance` is
/// guaranteed (a sweep that changes no value by more than `tolerance * (1 - gamma) / gamma`),
/// or `max_sweeps` sweeps. Each state's matrix game is solved exactly.
pub fn shapley(game: &Game, tolerance: f64, max_sweeps: usize) -> NashSolution {
    let model = Model::new(game);
    let (rows, cols) = (model.rows, model.cols);
    let gamma = model.gamma;
    let stop = tolerance * (1.0 - gamma) / gamma;
    let mut values = vec![0.0; model.len()];
    let mut m = [0.0; MAX_ACTIONS * MAX_ACTIONS];
    let mut sweeps = 0;
    let mut residual = f64::INFINITY;
    // A state's matrix changes only when a successor's value changes. `changed_at[k]` is
    // the last sweep in which value k moved; a state whose successors all stood still
    // since its own last solve keeps its value and is skipped.
    let mut changed_at = vec![0usize; model.len()];
    let mut solved_at = vec![0usize; model.len()];
    while sweeps < max_sweeps && residual > stop {
        sweeps += 1;
        residual = 0.0f64;
        for k in 0..model.len() {
            let block = model.row_block(k);
            let fresh = solved_at[k] == 0
                || block
                    .iter()
                    .any(|s| s.next != TERMINAL && changed_at[s.next as usize] >= solved_at[k]);
            if !fresh {
                continue;
            }
            model.matrix(k, &values, &mut m[..rows * cols]);
            let v = solve_small(&m[..rows * cols], rows, cols).value;
            solved_at[k] = sweeps;
            let delta = (v - values[k]).abs();
            if delta > 0.0 {
                changed_at[k] = sweeps;
                values[k] = v;
                residual = residual.max(delta);
            }
        }
    }
    let mut defender = PolicyTable::uniform(game, Role::Defender);
    let mut invader = PolicyTable::uniform(game, Role::Invader);
    for (k, &s) in model.states.iter().enumerate() {
        model.matrix(k, &values, &mut m[..rows * cols]);
        let sol = solve_small(&m[..rows * cols], rows, cols);
        defender.probs_mut(s).copy_from_slice(&sol.row[..rows]);
        invader.probs_mut(s).copy_from_slice(&sol.col[..cols]);
    }
    NashSolution {
        model,
        values,
        defender,
        invader,
        sweeps,
        residual,
        tolerance,
    }
}
