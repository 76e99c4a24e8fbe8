//! Figures and the reproduction of the paper's experiments.

pub mod plot;
pub mod reproduce;
