//! `territory`: the "guarding a territory" grid game (Lu & Schwartz, ACC 2010), its exact
//! solution, and the learners of the paper.
//!
//! The core (the game, the solver, policies, learners and in-process tournaments) is the
//! crate `territory-core` (`crates/core`), re-exported here under the same names, so that
//! `territory::game` and `territory_core::game` are one module. It depends on no runtime,
//! transport or database (`tests/floors.rs` checks its dependency tree).
//!
//! The library is built in floors, from the bottom up; a module uses only the modules of
//! its own floor and of the floors below it (`tests/floors.rs` checks every `crate::` and
//! `super::` path of non-test code against this list, and that ARCHITECTURE.md lists the
//! same floors):
//! 1. [`game`]: rules, presets, validation, state ids (pure, in the core). [`rng`]: the one
//!    seeded generator and its draws; it sits beside `game`, whose random starts draw
//!    from it.
//! 2. [`solve`]: matrix games, Shapley value iteration, best responses, exact evaluation
//!    (pure, in the core). [`policy`]: policy tables and their JSON form (pure, in the core).
//! 3. [`learn`]: the learners and the training loop (pure, in the core; randomness is
//!    passed in). [`tournament`]: round robins of fixed policies, standings and ratings
//!    (pure, in the core). [`store`]: durable records behind one trait (SQLite, or
//!    PostgreSQL shared by replicas). [`states`]: the statuses and kinds of matches,
//!    tournaments and trainings, as enums with the names the wire and the store write.
//! 4. [`app`]: the use cases. [`report`]: figures (SVG, PNG), learning curves (CSV) and
//!    the paper reproduction.
//! 5. [`http`]: the REST front end (axum). [`grpc`]: the gRPC front end (tonic). Both are
//!    thin adapters over `app`, never over each other. [`net`]: the accepting of their
//!    connections under the connection limits.
//! 6. [`cli`]: the commands. [`server`]: configuration, wiring, start-up, shutdown. The
//!    binary's `main` sits here too.

pub use territory_core::{game, learn, policy, rng, solve, tournament};

pub mod app;
pub mod cli;
pub mod grpc;
pub mod http;
pub mod net;
pub mod report;
pub mod server;
pub mod states;
pub mod store;
