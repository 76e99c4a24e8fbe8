//! `territory`: the "guarding a territory" grid game (Lu & Schwartz, ACC 2010), its exact
//! solution, and the learners of the paper.
//!
//! Floors, each using only the ones above it in this list:
//! - [`game`]: rules, presets, validation, state ids (pure).
//! - [`solve`]: matrix games, Shapley value iteration, best responses, exact evaluation (pure).
//! - [`policy`]: policy tables and their JSON form (pure).
//! - [`learn`]: the learners and the training loop (pure; randomness is passed in).
//! - [`tournament`]: round robins of fixed policies, standings and ratings (pure).
//! - [`report`]: figures (SVG, PNG) and the paper reproduction.

pub mod app;
pub mod cli;
pub mod game;
pub mod grpc;
pub mod http;
pub mod learn;
pub mod policy;
pub mod report;
pub mod rng;
pub mod server;
pub mod solve;
pub mod store;
pub mod tournament;
