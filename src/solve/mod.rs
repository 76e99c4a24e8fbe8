//! Exact solutions: matrix games, Shapley value iteration, best responses, exploitability
//! and the exact evaluation of a policy pair. Pure: no I/O.

pub mod matrix;
pub mod model;
pub mod response;
pub mod shapley;

pub use model::Model;
pub use response::{
    BestResponse, Evaluation, best_response, evaluate_exact, exploitability, policy_values,
};
pub use shapley::{NashSolution, SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, shapley};

#[cfg(test)]
mod tests;
