//! Figures and the reproduction of the paper's experiments.

mod curve;
pub mod plot;
pub mod reproduce;

pub use curve::curve_csv;
