//! Policies: a table of action distributions for one role over the live states of a game,
//! plus where it came from, and its JSON form `territory-policy/v1`.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::game::{Action, Cell, Game, GameSpec, Role, StateId};

/// The format tag of the JSON form.
pub const FORMAT: &str = "territory-policy/v1";

/// A distribution over one role's actions for every state of a game (dense by state id;
/// terminal states hold the uniform distribution and are never consulted).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyTable {
    role: Role,
    num_actions: usize,
    probs: Vec<f64>,
}

impl PolicyTable {
    /// The uniform policy of `role` in `game`.
    pub fn uniform(game: &Game, role: Role) -> PolicyTable {
        let n = game.num_actions(role);
        PolicyTable {
            role,
            num_actions: n,
            probs: vec![1.0 / n as f64; n * game.num_states()],
        }
    }

    /// A table filled state by state from `f`, which writes the distribution of a live
    /// state into its slice.
    pub fn from_fn(game: &Game, role: Role, mut f: impl FnMut(StateId, &mut [f64])) -> PolicyTable {
        let mut table = PolicyTable::uniform(game, role);
        for s in game.live_states() {
            f(s, table.probs_mut(s));
        }
        table
    }

    /// The role this table plays.
    pub fn role(&self) -> Role {
        self.role
    }

    /// Number of actions per state.
    pub fn num_actions(&self) -> usize {
        self.num_actions
    }

    /// Number of states (dense).
    pub fn num_states(&self) -> usize {
        self.probs.len() / self.num_actions
    }

    /// The distribution in state `s`.
    #[inline]
    pub fn probs(&self, s: StateId) -> &[f64] {
        let n = self.num_actions;
        &self.probs[s as usize * n..(s as usize + 1) * n]
    }

    /// The distribution in state `s`, for writing.
    #[inline]
    pub fn probs_mut(&mut self, s: StateId) -> &mut [f64] {
        let n = self.num_actions;
        &mut self.probs[s as usize * n..(s as usize + 1) * n]
    }

    /// Whether the table fits `game` for its role.
    pub fn fits(&self, game: &Game) -> bool {
        self.num_actions == game.num_actions(self.role) && self.num_states() == game.num_states()
    }
}

/// Where a policy came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// The learner or construction that produced it (`minimax-q`, `wolf-phc`, `nash`, ...).
    pub algorithm: String,
    /// The learner's parameters as given.
    pub parameters: serde_json::Value,
    /// Training iterations (0 for constructed policies).
    pub iterations: u64,
    /// The seed of the run (0 for constructed policies).
    pub seed: u64,
}

/// A policy for one role of one game.
#[derive(Clone, Debug, PartialEq)]
pub struct Policy {
    /// The game it was made for.
    pub game: GameSpec,
    /// Where it came from.
    pub meta: PolicyMeta,
    /// The action distributions.
    pub table: PolicyTable,
}

/// Why a policy could not be read or used.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// Not JSON, or not the shape of a policy file.
    #[error("malformed policy JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Another format or version.
    #[error("unsupported policy format {0:?} (expected \"{FORMAT}\")")]
    Format(String),
    /// Its game is not a valid game.
    #[error("the policy's `game`: {0}")]
    Game(crate::game::SpecJsonError),
    /// Made for another game.
    #[error("policy is for another game: {0}")]
    WrongGame(String),
    /// Made for the other role.
    #[error("policy is for the {found}, but the {expected} seat needs one")]
    WrongRole {
        /// The role asked for.
        expected: Role,
        /// The policy's role.
        found: Role,
    },
    /// The table is inconsistent with the game.
    #[error("invalid policy table: {0}")]
    Table(String),
    /// The content hash does not match the content.
    #[error("policy hash {stored} does not match its content (computed {computed})")]
    Hash {
        /// The hash in the file.
        stored: String,
        /// The hash of what the file holds.
        computed: String,
    },
}

/// A policy document, `territory-policy/v1`: a policy as a file, an upload or a download.
/// Every live state of the game appears once, with a distribution over the role's actions
/// (in the order of `actions`) that sums to 1; `hash` (optional on upload) is checked
/// against the content.
#[derive(Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", schema(as = PolicyDocument))]
pub struct PolicyFile {
    /// Always `territory-policy/v1`.
    #[cfg_attr(feature = "openapi", schema(pattern = "^territory-policy/v1$"))]
    pub format: String,
    /// The role it plays.
    pub role: Role,
    /// The game it was made for.
    #[cfg_attr(feature = "openapi", schema(value_type = GameSpec))]
    pub game: serde_json::Value,
    /// The algorithm that made it (free text, e.g. `minimax-q` or `my-agent`).
    pub algorithm: String,
    /// Learner parameters (a JSON object, free-form).
    #[serde(default)]
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Object>))]
    pub parameters: Option<serde_json::Map<String, serde_json::Value>>,
    /// Training iterations.
    #[serde(default)]
    pub iterations: u64,
    /// Training seed.
    #[serde(default)]
    pub seed: u64,
    /// The role's actions, in the game's order; `probs` follow this order.
    #[cfg_attr(feature = "openapi", schema(min_items = 1))]
    pub actions: Vec<Action>,
    /// One entry per live state of the game.
    pub states: Vec<StateEntry>,
    /// `sha256:<hex>` of the content; checked when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(pattern = "^sha256:[0-9a-f]{64}$"))]
    pub hash: Option<String>,
}

/// One state of a policy document: both cells and the action distribution there.
#[derive(Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", schema(as = PolicyState))]
pub struct StateEntry {
    /// The invader's cell.
    pub invader: Cell,
    /// The defender's cell.
    pub defender: Cell,
    /// Probabilities of the role's actions, in the order of the document's `actions`.
    #[cfg_attr(feature = "openapi", schema(min_items = 1))]
    pub probs: Vec<f64>,
}

/// Whether two specs have the same rules (grid, territory, capture, actions, rewards,
/// discount): then a policy for one is a policy for the other. Starts and the step cap
/// do not change the state space or the dynamics.
pub fn same_rules(a: &GameSpec, b: &GameSpec) -> bool {
    a.width() == b.width()
        && a.height() == b.height()
        && a.territory() == b.territory()
        && a.capture() == b.capture()
        && a.actions(Role::Invader) == b.actions(Role::Invader)
        && a.actions(Role::Defender) == b.actions(Role::Defender)
        && a.invasion_reward() == b.invasion_reward()
        && a.discount() == b.discount()
}

fn describe(spec: &GameSpec) -> String {
    format!(
        "{}x{} grid, territory {}, {} capture, invader actions {:?}, defender actions {:?}, invasion reward {}, discount {}",
        spec.width(),
        spec.height(),
        spec.territory(),
        spec.capture().name(),
        spec.actions(Role::Invader)
            .iter()
            .map(|a| a.name())
            .collect::<Vec<_>>(),
        spec.actions(Role::Defender)
            .iter()
            .map(|a| a.name())
            .collect::<Vec<_>>(),
        spec.invasion_reward(),
        spec.discount()
    )
}

impl Policy {
    /// The content hash: SHA-256 over the role, the game's rules and the table, as
    /// `sha256:<hex>`. Metadata is not part of the content.
    pub fn content_hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(FORMAT.as_bytes());
        h.update(self.table.role.name().as_bytes());
        h.update(self.game.to_json().to_string().as_bytes());
        for p in &self.table.probs {
            h.update(p.to_le_bytes());
        }
        format!("sha256:{}", hex::encode(h.finalize()))
    }

    /// Checks that this policy can play `role` in `spec`.
    pub fn check_fits(&self, spec: &GameSpec, role: Role) -> Result<(), PolicyError> {
        if !same_rules(&self.game, spec) {
            return Err(PolicyError::WrongGame(format!(
                "made for a {}, asked to play a {}",
                describe(&self.game),
                describe(spec)
            )));
        }
        if self.table.role != role {
            return Err(PolicyError::WrongRole {
                expected: role,
                found: self.table.role,
            });
        }
        Ok(())
    }

    /// The JSON form (`territory-policy/v1`): live states only, each with both cells.
    pub fn to_json(&self) -> serde_json::Value {
        let game = Game::new(self.game.clone());
        let states = game
            .live_states()
            .map(|s| {
                let (invader, defender) = game.position(s);
                StateEntry {
                    invader,
                    defender,
                    probs: self.table.probs(s).to_vec(),
                }
            })
            .collect();
        let file = PolicyFile {
            format: FORMAT.into(),
            role: self.table.role,
            game: self.game.to_json(),
            algorithm: self.meta.algorithm.clone(),
            parameters: match &self.meta.parameters {
                serde_json::Value::Object(o) => Some(o.clone()),
                _ => None,
            },
            iterations: self.meta.iterations,
            seed: self.meta.seed,
            actions: self.game.actions(self.table.role).to_vec(),
            states,
            hash: Some(self.content_hash()),
        };
        serde_json::to_value(file).expect("a policy always serialises")
    }

    /// Reads the JSON form, checking the format, the table against the game (every live
    /// state once, distributions that sum to 1) and the hash when present.
    pub fn from_json(text: &str) -> Result<Policy, PolicyError> {
        let file: PolicyFile = serde_json::from_str(text)?;
        if file.format != FORMAT {
            return Err(PolicyError::Format(file.format));
        }
        let spec = GameSpec::from_value(file.game).map_err(PolicyError::Game)?;
        let game = Game::new(spec.clone());
        let role = file.role;
        if file.actions != spec.actions(role) {
            return Err(PolicyError::Table(format!(
                "actions {:?} are not the game's {} actions {:?}",
                file.actions.iter().map(|a| a.name()).collect::<Vec<_>>(),
                role,
                spec.actions(role)
                    .iter()
                    .map(|a| a.name())
                    .collect::<Vec<_>>()
            )));
        }
        let mut table = PolicyTable::uniform(&game, role);
        let mut seen = vec![false; game.num_states()];
        let n = table.num_actions;
        let on_grid = |c: Cell| c.x < spec.width() && c.y < spec.height();
        for entry in &file.states {
            if !on_grid(entry.invader) || !on_grid(entry.defender) {
                return Err(PolicyError::Table(format!(
                    "state invader {} defender {} is off the grid",
                    entry.invader, entry.defender
                )));
            }
            let s = game.state_id(entry.invader, entry.defender);
            let at = || {
                format!(
                    "state invader {} defender {}",
                    entry.invader, entry.defender
                )
            };
            if !game.is_live(s) {
                return Err(PolicyError::Table(format!("{} is terminal", at())));
            }
            if std::mem::replace(&mut seen[s as usize], true) {
                return Err(PolicyError::Table(format!("{} appears twice", at())));
            }
            if entry.probs.len() != n {
                return Err(PolicyError::Table(format!(
                    "{} has {} probabilities for {} actions",
                    at(),
                    entry.probs.len(),
                    n
                )));
            }
            if entry.probs.iter().any(|p| !p.is_finite() || *p < 0.0) {
                return Err(PolicyError::Table(format!(
                    "{} has a negative or non-finite probability",
                    at()
                )));
            }
            let sum: f64 = entry.probs.iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(PolicyError::Table(format!(
                    "{}: probabilities sum to {sum}, not 1",
                    at()
                )));
            }
            table.probs_mut(s).copy_from_slice(&entry.probs);
        }
        if let Some(s) = game.live_states().find(|&s| !seen[s as usize]) {
            let (i, d) = game.position(s);
            return Err(PolicyError::Table(format!(
                "state invader {i} defender {d} is missing"
            )));
        }
        let policy = Policy {
            game: spec,
            meta: PolicyMeta {
                algorithm: file.algorithm,
                parameters: file
                    .parameters
                    .map_or(serde_json::Value::Null, serde_json::Value::Object),
                iterations: file.iterations,
                seed: file.seed,
            },
            table,
        };
        if let Some(stored) = file.hash {
            let computed = policy.content_hash();
            if stored != computed {
                return Err(PolicyError::Hash { stored, computed });
            }
        }
        Ok(policy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::preset;

    fn sample() -> Policy {
        let game = Game::new(preset("paper-6x6").unwrap());
        let table = PolicyTable::from_fn(&game, Role::Defender, |s, p| {
            let k = s as usize % 4;
            p.fill(0.1);
            p[k] = 0.7;
        });
        Policy {
            game: game.spec().clone(),
            meta: PolicyMeta {
                algorithm: "test".into(),
                parameters: serde_json::json!({"x": 1}),
                iterations: 5,
                seed: 9,
            },
            table,
        }
    }

    #[test]
    fn json_round_trip_keeps_table_and_hash() {
        let p = sample();
        let text = p.to_json().to_string();
        let q = Policy::from_json(&text).unwrap();
        assert_eq!(p, q);
        assert_eq!(p.content_hash(), q.content_hash());
        assert!(text.contains("\"format\":\"territory-policy/v1\""));
    }

    #[test]
    fn tampering_and_misuse_are_clear_errors() {
        let p = sample();
        let mut v = p.to_json();
        v["states"][0]["probs"] = serde_json::json!([0.25, 0.25, 0.25, 0.25]);
        assert!(matches!(
            Policy::from_json(&v.to_string()),
            Err(PolicyError::Hash { .. })
        ));

        let mut v = p.to_json();
        v["states"][0]["probs"] = serde_json::json!([0.5, 0.25, 0.25, 0.25]);
        v.as_object_mut().unwrap().remove("hash");
        let e = Policy::from_json(&v.to_string()).unwrap_err();
        assert!(e.to_string().contains("sum to 1.25"), "{e}");

        let mut v = p.to_json();
        v["states"].as_array_mut().unwrap().pop();
        v.as_object_mut().unwrap().remove("hash");
        assert!(
            Policy::from_json(&v.to_string())
                .unwrap_err()
                .to_string()
                .contains("missing")
        );

        let mut v = p.to_json();
        v["format"] = "territory-policy/v0".into();
        assert!(matches!(
            Policy::from_json(&v.to_string()),
            Err(PolicyError::Format(_))
        ));

        let two = preset("paper-2x2").unwrap();
        let e = p.check_fits(&two, Role::Defender).unwrap_err();
        assert!(matches!(e, PolicyError::WrongGame(_)));
        assert!(e.to_string().contains("2x2 grid"), "{e}");
        let e = p.check_fits(p.game(), Role::Invader).unwrap_err();
        assert!(e.to_string().contains("defender"), "{e}");
        assert!(p.check_fits(p.game(), Role::Defender).is_ok());
    }

    impl Policy {
        fn game(&self) -> &GameSpec {
            &self.game
        }
    }
}
