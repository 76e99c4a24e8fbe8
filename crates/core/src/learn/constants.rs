//! Named parameter sets: the constants of the paper, of OpenSpiel and of this
//! repository's reproduction, each available by name (`ALGO:constants=NAME`, other keys
//! override single values: `wolf-phc:constants=openspiel,exploration=0.1`).
//!
//! The defaults of each learner (its `Default` parameters) are the ones that converge in
//! self-play with random starts on both presets and on other grids of the family; the
//! sets here are what other work used, kept so that its runs can be repeated.

use serde_json::{Map, Value, json};

use super::{Algorithm, LearnerSpec};

/// One named set of constants.
#[derive(Clone, Copy, Debug)]
pub struct NamedConstants {
    /// The algorithm it belongs to.
    pub algorithm: Algorithm,
    /// Its name.
    pub name: &'static str,
    /// Where it comes from.
    pub about: &'static str,
}

/// Every named set.
pub const NAMED: [NamedConstants; 5] = [
    NamedConstants {
        algorithm: Algorithm::MinimaxQ,
        name: "paper",
        about: "Littman's and the paper's: one learning rate, 1.0 decaying geometrically to 0.01 over 10^6 updates; exploration 0.2",
    },
    NamedConstants {
        algorithm: Algorithm::QLearning,
        name: "paper",
        about: "Minimax-Q's schedule of the paper: 1.0 decaying geometrically to 0.01 over 10^6 updates; exploration 0.2",
    },
    NamedConstants {
        algorithm: Algorithm::WolfPhc,
        name: "openspiel",
        about: "OpenSpiel's: alpha = 1/(100 + t/10000), delta_win = 1/(20000 + t), delta_lose = 2 delta_win; exploration 0.2",
    },
    NamedConstants {
        algorithm: Algorithm::WolfPhc,
        name: "reproduction",
        about: "what `territory reproduce` runs the paper's WoLF-PHC experiments with: OpenSpiel's alpha, delta_win = 1/(500 + t), delta_lose = 1/(125 + t/2); exploration 0.05",
    },
    NamedConstants {
        algorithm: Algorithm::Phc,
        name: "openspiel",
        about: "OpenSpiel's: alpha = 1/(100 + t/10000), delta = 1/(20000 + t); exploration 0.2",
    },
];

fn openspiel_phc() -> Value {
    json!({
        "exploration": 0.2,
        "alpha_c": 100.0, "alpha_d": 10_000.0,
        "delta_win_c": 20_000.0, "delta_win_d": 1.0,
        "delta_lose_c": 10_000.0, "delta_lose_d": 2.0,
    })
}

/// The parameters of a named set, or `None` when `algorithm` has no set of that name.
pub fn named(algorithm: Algorithm, name: &str) -> Option<Map<String, Value>> {
    let value = match (algorithm, name) {
        (Algorithm::MinimaxQ | Algorithm::QLearning, "paper") => json!({
            "exploration": 0.2, "schedule": "global",
            "alpha": 1.0, "alpha_final": 0.01, "decay_updates": 1_000_000,
        }),
        (Algorithm::WolfPhc | Algorithm::Phc, "openspiel") => openspiel_phc(),
        (Algorithm::WolfPhc, "reproduction") => {
            let mut v = openspiel_phc();
            v["exploration"] = 0.05.into();
            v["delta_win_c"] = 500.0.into();
            v["delta_lose_c"] = 125.0.into();
            v
        }
        _ => return None,
    };
    match value {
        Value::Object(map) => Some(map),
        _ => unreachable!("every named set is an object"),
    }
}

/// The names of `algorithm`'s sets.
pub fn names(algorithm: Algorithm) -> Vec<&'static str> {
    NAMED
        .iter()
        .filter(|c| c.algorithm == algorithm)
        .map(|c| c.name)
        .collect()
}

/// Minimax-Q with the paper's constants.
pub fn minimax_q_paper() -> LearnerSpec {
    LearnerSpec::new(Algorithm::MinimaxQ).with("constants", "paper")
}

/// WoLF-PHC with the constants of the paper's reproduction.
pub fn wolf_reproduction() -> LearnerSpec {
    LearnerSpec::new(Algorithm::WolfPhc).with("constants", "reproduction")
}

/// WoLF-PHC with OpenSpiel's constants.
pub fn wolf_openspiel() -> LearnerSpec {
    LearnerSpec::new(Algorithm::WolfPhc).with("constants", "openspiel")
}
