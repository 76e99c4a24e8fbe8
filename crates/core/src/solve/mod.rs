//! Exact solutions: matrix games, Shapley value iteration, best responses, exploitability
//! and the exact evaluation of a policy pair. Pure: no I/O.

pub mod matrix;
pub mod model;
pub mod nash_conv;
pub mod response;
pub mod shapley;
pub mod warm;

pub use model::Model;
pub use nash_conv::{PairGaps, RoleGaps, all_starts, exploitability_both, pair_gaps, pair_gaps_at};
pub use response::{
    BestResponse, Evaluation, best_response, evaluate_exact, exploitability, policy_values,
};
pub use shapley::{NashSolution, SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, shapley};

#[cfg(test)]
mod tests;
