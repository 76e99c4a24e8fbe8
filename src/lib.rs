//! `territory`: the "guarding a territory" grid game (Lu & Schwartz, ACC 2010), its exact
//! solution, and the learners of the paper.
//!
//! The library is built in floors, from the bottom up; a module uses only the modules of
//! its own floor and of the floors below it (`tests/floors.rs` checks every `crate::` and
//! `super::` path of non-test code against this list, and that ARCHITECTURE.md lists the
//! same floors):
//! 1. [`game`]: rules, presets, validation, state ids (pure). [`rng`]: the one seeded
//!    generator and its draws; it sits beside `game`, whose random starts draw from it.
//! 2. [`solve`]: matrix games, Shapley value iteration, best responses, exact evaluation
//!    (pure). [`policy`]: policy tables and their JSON form (pure).
//! 3. [`learn`]: the learners and the training loop (pure; randomness is passed in).
//!    [`tournament`]: round robins of fixed policies, standings and ratings (pure).
//!    [`store`]: durable records behind one trait (SQLite, or PostgreSQL shared by replicas).
//! 4. [`app`]: the use cases. [`report`]: figures (SVG, PNG), learning curves (CSV) and
//!    the paper reproduction.
//! 5. [`http`]: the REST front end (axum). [`grpc`]: the gRPC front end (tonic). Both are
//!    thin adapters over `app`, never over each other. [`net`]: the accepting of their
//!    connections under the connection limits.
//! 6. [`cli`]: the commands. [`server`]: configuration, wiring, start-up, shutdown. The
//!    binary's `main` sits here too.

pub mod app;
pub mod cli;
pub mod game;
pub mod grpc;
pub mod http;
pub mod learn;
pub mod net;
pub mod policy;
pub mod report;
pub mod rng;
pub mod server;
pub mod solve;
pub mod store;
pub mod tournament;
