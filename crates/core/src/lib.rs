//! `territory-core`: the "guarding a territory" grid game (Lu & Schwartz, ACC 2010), its
//! exact solution, and the learners of the paper, with no runtime, transport or database.
//! The server (`territory`) is built on it; a researcher can depend on it alone.
//!
//! The crate is built in floors, from the bottom up; a module uses only the modules of
//! its own floor and of the floors below it (the server's `tests/floors.rs` checks every
//! `crate::` and `super::` path of non-test code against this list):
//! 1. [`game`]: rules, presets, validation, state ids. [`rng`]: the one seeded generator
//!    and its draws; it sits beside `game`, whose random starts draw from it.
//! 2. [`solve`]: matrix games, Shapley value iteration, best responses, exact evaluation.
//!    [`policy`]: policy tables and their JSON form.
//! 3. [`learn`]: the learners, the training loop and the reference plans (randomness is
//!    passed in). [`tournament`]: round robins of fixed policies, standings and ratings.
//!
//! With the `openapi` feature, the wire types also describe themselves as OpenAPI
//! schemas (`utoipa`), for the server's REST front end.

pub mod game;
pub mod learn;
pub mod policy;
pub mod rng;
pub mod solve;
pub mod tournament;
