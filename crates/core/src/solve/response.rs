//! Best responses to fixed policies, exploitability, and the exact evaluation of a policy
//! pair.

use super::model::{Model, TERMINAL};
use super::shapley::NashSolution;
use crate::game::{Game, OutcomeKind, Role};
use crate::policy::PolicyTable;

/// A best response of one role to a fixed policy of the other.
#[derive(Clone, Debug)]
pub struct BestResponse {
    /// The responding role.
    pub role: Role,
    /// The defender's value in every live state (by ordinal) when the response meets the
    /// fixed policy.
    pub values: Vec<f64>,
    /// The response: a pure policy (ties go to the lowest action index).
    pub policy: PolicyTable,
    /// The mean of `values` over the start states.
    pub start_value: f64,
    /// Sweeps until the stopping rule held.
    pub sweeps: usize,
}

/// The best response of `fixed.role().other()` to `fixed`, by value iteration on the MDP
/// the fixed policy leaves, until `|V - V_br|_inf <= tolerance` is guaranteed.
pub fn best_response(
    game: &Game,
    model: &Model,
    fixed: &PolicyTable,
    tolerance: f64,
) -> BestResponse {
    assert!(fixed.fits(game), "policy table does not fit the game");
    let role = fixed.role().other();
    let (rows, cols) = (model.rows, model.cols);
    let stop = tolerance * (1.0 - model.gamma) / model.gamma;
    let mut values = vec![0.0; model.len()];
    let mut choice = vec![0usize; model.len()];
    let mut m = vec![0.0; rows * cols];
    let mut sweeps = 0;
    loop {
        sweeps += 1;
        let mut residual = 0.0f64;
        for k in 0..model.len() {
            model.matrix(k, &values, &mut m);
            let p = fixed.probs(model.states[k]);
            // Expected value of each own action against the fixed mix.
            let (best, v) = match role {
                Role::Defender => (0..rows)
                    .map(|d| (d, (0..cols).map(|i| p[i] * m[d * cols + i]).sum::<f64>()))
                    .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a }),
                Role::Invader => (0..cols)
                    .map(|i| (i, (0..rows).map(|d| p[d] * m[d * cols + i]).sum::<f64>()))
                    .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a }),
            };
            residual = residual.max((v - values[k]).abs());
            values[k] = v;
            choice[k] = best;
        }
        if residual <= stop || sweeps >= 100_000 {
            break;
        }
    }
    let policy = PolicyTable::from_fn(game, role, |s, out| {
        out.fill(0.0);
        out[choice[model.ordinal[s as usize] as usize]] = 1.0;
    });
    let start_value = model.start_value(game, &values);
    BestResponse {
        role,
        values,
        policy,
        start_value,
        sweeps,
    }
}

/// How much a best responder gains against `policy` over the value of the game, at the
/// start (in the defender's discounted reward). Zero for a Nash policy, never negative
/// beyond the solver tolerance.
pub fn exploitability(
    game: &Game,
    nash: &NashSolution,
    policy: &PolicyTable,
    tolerance: f64,
) -> f64 {
    let br = best_response(game, &nash.model, policy, tolerance);
    let v_star = nash.start_value(game);
    match policy.role() {
        Role::Defender => v_star - br.start_value,
        Role::Invader => br.start_value - v_star,
    }
}

/// The defender's expected discounted reward from every live state when both policies
/// are played (by ordinal), to `tolerance`.
pub fn policy_values(
    model: &Model,
    defender: &PolicyTable,
    invader: &PolicyTable,
    tolerance: f64,
) -> Vec<f64> {
    let (rows, cols) = (model.rows, model.cols);
    let stop = tolerance * (1.0 - model.gamma) / model.gamma;
    let mut values = vec![0.0; model.len()];
    let mut m = vec![0.0; rows * cols];
    for _ in 0..100_000 {
        let mut residual = 0.0f64;
        for k in 0..model.len() {
            model.matrix(k, &values, &mut m);
            let s = model.states[k];
            let (pd, pi) = (defender.probs(s), invader.probs(s));
            let mut v = 0.0;
            for d in 0..rows {
                for i in 0..cols {
                    v += pd[d] * pi[i] * m[d * cols + i];
                }
            }
            residual = residual.max((v - values[k]).abs());
            values[k] = v;
        }
        if residual <= stop {
            break;
        }
    }
    values
}

/// The exact statistics of evaluation play from the start (capped at `max_steps`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// Expected terminal distance (invasions count 0, truncations their distance then).
    pub mean_distance: f64,
    /// Probability that an episode ends in a capture.
    pub capture_rate: f64,
    /// Probability that it ends in an invasion.
    pub invasion_rate: f64,
    /// Probability that it reaches the step cap.
    pub truncation_rate: f64,
    /// Expected number of moves.
    pub mean_steps: f64,
    /// The defender's expected discounted reward.
    pub defender_return: f64,
}

/// Evaluates a policy pair exactly by pushing the distribution over positions through
/// the induced Markov chain for `max_steps` moves from the (uniform) start distribution.
pub fn evaluate_exact(game: &Game, defender: &PolicyTable, invader: &PolicyTable) -> Evaluation {
    assert!(
        defender.fits(game) && invader.fits(game),
        "policy does not fit the game"
    );
    let model = Model::new(game);
    let (rows, cols) = (model.rows, model.cols);
    let starts = game.start_states();
    let mut mass = vec![0.0; model.len()];
    for &s in &starts {
        mass[model.ordinal[s as usize] as usize] += 1.0 / starts.len() as f64;
    }
    let mut next = vec![0.0; model.len()];
    let mut out = Evaluation {
        mean_distance: 0.0,
        capture_rate: 0.0,
        invasion_rate: 0.0,
        truncation_rate: 0.0,
        mean_steps: 0.0,
        defender_return: 0.0,
    };
    let max_steps = game.spec().max_steps();
    let mut discount = 1.0;
    for step in 1..=max_steps {
        let mut live = 0.0;
        for (k, &w) in mass.iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            let s = model.states[k];
            let (pd, pi) = (defender.probs(s), invader.probs(s));
            let block = model.row_block(k);
            for d in 0..rows {
                if pd[d] == 0.0 {
                    continue;
                }
                for i in 0..cols {
                    let p = w * pd[d] * pi[i];
                    if p == 0.0 {
                        continue;
                    }
                    let succ = block[d * cols + i];
                    if succ.next == TERMINAL {
                        let st = game.step(s, i, d);
                        out.mean_distance += p * st.outcome.distance as f64;
                        out.mean_steps += p * step as f64;
                        out.defender_return += p * discount * succ.reward;
                        match st.outcome.kind {
                            OutcomeKind::Capture => out.capture_rate += p,
                            _ => out.invasion_rate += p,
                        }
                    } else {
                        next[succ.next as usize] += p;
                        live += p;
                    }
                }
            }
        }
        std::mem::swap(&mut mass, &mut next);
        next.fill(0.0);
        discount *= model.gamma;
        if live < 1e-15 {
            break;
        }
    }
    // Whatever is still live after the last move was truncated there.
    for (k, &w) in mass.iter().enumerate() {
        if w > 0.0 {
            let (inv, _) = game.position(model.states[k]);
            out.truncation_rate += w;
            out.mean_distance += w * inv.manhattan(game.spec().territory()) as f64;
            out.mean_steps += w * max_steps as f64;
        }
    }
    out
}
