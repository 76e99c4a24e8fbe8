//! Naming a learner: `ALGO` or `ALGO:key=value,key=value` (`constants=NAME` starts from
//! a named parameter set), and building it.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{
    AnyLearner, Fixed, MinimaxQ, MinimaxQParams, ModelBased, ModelBasedParams, NashQ, NashQParams,
    Phc, PhcParams, QLearning, QLearningParams, SmoothFp, SmoothFpParams,
};
use crate::game::{Game, Role};

/// The algorithms a player can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Algorithm {
    /// Minimax-Q, Littman 1994 (learns).
    #[serde(rename = "minimax-q")]
    MinimaxQ,
    /// WoLF-PHC, Bowling & Veloso 2002 (learns).
    #[serde(rename = "wolf-phc")]
    WolfPhc,
    /// Policy hill-climbing, Bowling & Veloso 2002 (learns).
    #[serde(rename = "phc")]
    Phc,
    /// Independent Q-learning, Watkins 1989 (learns).
    #[serde(rename = "q-learning")]
    QLearning,
    /// Optimistic Nash Q-learning, Bai, Jin & Yu 2020 (learns).
    #[serde(rename = "nash-q")]
    NashQ,
    /// Smooth fictitious play over per-state matrix games, after Sayin, Parise &
    /// Ozdaglar 2022 and Baudin & Laraki 2022 (learns).
    #[serde(rename = "smooth-fp")]
    SmoothFp,
    /// The model-based baseline: the estimated model solved, with R-max's optimism,
    /// Brafman & Tennenholtz 2002 (learns).
    #[serde(rename = "model-based")]
    ModelBased,
    /// Uniform random (fixed).
    #[serde(rename = "random")]
    Random,
    /// The exact Nash policy (fixed).
    #[serde(rename = "nash")]
    Nash,
    /// The paper's fixed invader, right 0.8 / down 0.2 (fixed).
    #[serde(rename = "fixed-0.8-right")]
    FixedRight08,
}

/// Every algorithm with its name.
pub const ALGORITHMS: [(Algorithm, &str); 10] = [
    (Algorithm::MinimaxQ, "minimax-q"),
    (Algorithm::WolfPhc, "wolf-phc"),
    (Algorithm::Phc, "phc"),
    (Algorithm::QLearning, "q-learning"),
    (Algorithm::NashQ, "nash-q"),
    (Algorithm::SmoothFp, "smooth-fp"),
    (Algorithm::ModelBased, "model-based"),
    (Algorithm::Random, "random"),
    (Algorithm::Nash, "nash"),
    (Algorithm::FixedRight08, "fixed-0.8-right"),
];

impl Algorithm {
    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        ALGORITHMS
            .iter()
            .find(|(a, _)| *a == self)
            .map(|(_, n)| *n)
            .expect("listed")
    }

    /// Whether it learns from play.
    pub fn learns(self) -> bool {
        matches!(
            self,
            Algorithm::MinimaxQ
                | Algorithm::WolfPhc
                | Algorithm::Phc
                | Algorithm::QLearning
                | Algorithm::NashQ
                | Algorithm::SmoothFp
                | Algorithm::ModelBased
        )
    }
}

impl fmt::Display for Algorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Algorithm {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, LearnError> {
        ALGORITHMS
            .iter()
            .find(|(_, n)| *n == s)
            .map(|(a, _)| *a)
            .ok_or_else(|| LearnError::UnknownAlgorithm(s.to_string()))
    }
}

/// Why a learner could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LearnError {
    /// No such algorithm.
    #[error(
        "unknown algorithm {0:?} (known: minimax-q, wolf-phc, phc, q-learning, nash-q, smooth-fp, model-based, random, nash, fixed-0.8-right)"
    )]
    UnknownAlgorithm(String),
    /// A parameter is unknown or out of range.
    #[error("bad parameters for {algorithm}: {message}")]
    Params {
        /// The algorithm.
        algorithm: Algorithm,
        /// What is wrong.
        message: String,
    },
    /// The algorithm cannot play this role in this game.
    #[error("{algorithm} cannot play the {role} here: {message}")]
    Unsupported {
        /// The algorithm.
        algorithm: Algorithm,
        /// The role asked for.
        role: Role,
        /// Why not.
        message: String,
    },
}

/// An algorithm and the parameters that differ from its defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct LearnerSpec {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// Parameters (JSON object; omitted ones take the algorithm's defaults).
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub params: serde_json::Map<String, serde_json::Value>,
}

impl LearnerSpec {
    /// The algorithm with its defaults.
    pub fn new(algorithm: Algorithm) -> LearnerSpec {
        LearnerSpec {
            algorithm,
            params: Default::default(),
        }
    }

    /// Sets one parameter.
    pub fn with(mut self, key: &str, value: impl Into<serde_json::Value>) -> LearnerSpec {
        self.params.insert(key.to_string(), value.into());
        self
    }
}

impl FromStr for LearnerSpec {
    type Err = LearnError;
    /// `ALGO` or `ALGO:key=value,key=value` (values are JSON numbers, booleans or strings).
    fn from_str(s: &str) -> Result<Self, LearnError> {
        let (name, rest) = s.split_once(':').unwrap_or((s, ""));
        let algorithm: Algorithm = name.parse()?;
        let mut spec = LearnerSpec::new(algorithm);
        for pair in rest.split(',').filter(|p| !p.is_empty()) {
            let Some((k, v)) = pair.split_once('=') else {
                return Err(LearnError::Params {
                    algorithm,
                    message: format!("expected key=value, got {pair:?}"),
                });
            };
            let value =
                serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::String(v.into()));
            spec.params.insert(k.trim().to_string(), value);
        }
        Ok(spec)
    }
}

/// The parameters of `spec` as given, over its named set when it names one.
fn params<T: serde::de::DeserializeOwned>(spec: &LearnerSpec) -> Result<T, LearnError> {
    let bad = |message: String| LearnError::Params {
        algorithm: spec.algorithm,
        message,
    };
    let mut map = spec.params.clone();
    if let Some(name) = map.remove("constants") {
        let name = name
            .as_str()
            .ok_or_else(|| bad(format!("constants must be a name, got {name}")))?;
        let mut base = super::constants::named(spec.algorithm, name).ok_or_else(|| {
            let known = super::constants::names(spec.algorithm);
            bad(if known.is_empty() {
                format!("it has no named constants (asked for {name:?})")
            } else {
                format!("no constants named {name:?} (known: {})", known.join(", "))
            })
        })?;
        base.extend(map);
        map = base;
    }
    serde_json::from_value(serde_json::Value::Object(map)).map_err(|e| bad(e.to_string()))
}

/// Builds a fresh player of `role` in `game`. `nash` supplies the exact solution for the
/// `nash` algorithm (solved here when absent).
pub fn build_learner(
    game: &Game,
    role: Role,
    spec: &LearnerSpec,
    nash: Option<&crate::solve::NashSolution>,
) -> Result<AnyLearner, LearnError> {
    let bad = |message: String| LearnError::Params {
        algorithm: spec.algorithm,
        message,
    };
    let no_params = || {
        if spec.params.is_empty() {
            Ok(())
        } else {
            Err(bad(format!(
                "takes no parameters, got {:?}",
                spec.params.keys().collect::<Vec<_>>()
            )))
        }
    };
    Ok(match spec.algorithm {
        Algorithm::MinimaxQ => {
            let p: MinimaxQParams = params(spec)?;
            p.validate().map_err(bad)?;
            AnyLearner::MinimaxQ(MinimaxQ::new(game, role, p))
        }
        Algorithm::NashQ => {
            let p: NashQParams = params(spec)?;
            p.validate().map_err(bad)?;
            AnyLearner::NashQ(NashQ::new(game, role, p))
        }
        Algorithm::SmoothFp => {
            let p: SmoothFpParams = params(spec)?;
            p.validate().map_err(bad)?;
            AnyLearner::SmoothFp(SmoothFp::new(game, role, p))
        }
        Algorithm::ModelBased => {
            let p: ModelBasedParams = params(spec)?;
            p.validate().map_err(bad)?;
            AnyLearner::ModelBased(ModelBased::new(game, role, p))
        }
        Algorithm::QLearning => {
            let p: QLearningParams = params(spec)?;
            p.validate().map_err(bad)?;
            AnyLearner::QLearning(QLearning::new(game, role, p))
        }
        Algorithm::WolfPhc | Algorithm::Phc => {
            let wolf = spec.algorithm == Algorithm::WolfPhc;
            let p: PhcParams = params(spec)?;
            p.validate(wolf).map_err(bad)?;
            AnyLearner::Phc(Phc::new(game, role, p, wolf))
        }
        Algorithm::Random => {
            no_params()?;
            AnyLearner::Fixed(Fixed::new("random", super::random_policy(game, role)))
        }
        Algorithm::Nash => {
            no_params()?;
            let table = match nash {
                Some(n) => n.policy(role).clone(),
                None => crate::solve::shapley(
                    game,
                    crate::solve::SHAPLEY_TOLERANCE,
                    crate::solve::SHAPLEY_MAX_SWEEPS,
                )
                .policy(role)
                .clone(),
            };
            AnyLearner::Fixed(Fixed::new("nash", table))
        }
        Algorithm::FixedRight08 => {
            no_params()?;
            if role != Role::Invader {
                return Err(LearnError::Unsupported {
                    algorithm: spec.algorithm,
                    role,
                    message: "it is an invader policy".into(),
                });
            }
            let table = super::fixed_right_08(game).map_err(|message| LearnError::Unsupported {
                algorithm: spec.algorithm,
                role,
                message,
            })?;
            AnyLearner::Fixed(Fixed::new("fixed-0.8-right", table))
        }
    })
}
