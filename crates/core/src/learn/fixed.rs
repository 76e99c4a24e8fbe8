//! Players that do not learn: a fixed table, the uniform random policy, the paper's
//! "right 0.8 / down 0.2" invader, and the exact solver's Nash policy.

use super::{Learner, Transition};
use crate::game::{Action, Game, Role, StateId};
use crate::policy::{Policy, PolicyMeta, PolicyTable};
use crate::rng::{TerritoryRng, sample};

/// A player that draws from a fixed table and ignores what happens.
#[derive(Clone, Debug)]
pub struct Fixed {
    name: String,
    table: PolicyTable,
    /// Where a table loaded from a policy came from; kept when the policy is saved again.
    origin: Option<PolicyMeta>,
}

impl Fixed {
    /// A fixed player named `name` (reported as its algorithm) playing `table`.
    pub fn new(name: impl Into<String>, table: PolicyTable) -> Fixed {
        Fixed {
            name: name.into(),
            table,
            origin: None,
        }
    }

    /// A fixed player playing a stored policy; saving it again keeps the policy's own
    /// provenance (algorithm, parameters, iterations, seed).
    pub fn from_policy(policy: Policy) -> Fixed {
        Fixed {
            name: policy.meta.algorithm.clone(),
            table: policy.table,
            origin: Some(policy.meta),
        }
    }

    /// The table it plays.
    pub fn table(&self) -> &PolicyTable {
        &self.table
    }
}

impl Learner for Fixed {
    fn role(&self) -> Role {
        self.table.role()
    }
    fn algorithm(&self) -> &str {
        &self.name
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::json!({})
    }
    #[inline]
    fn act(&mut self, s: StateId, rng: &mut TerritoryRng) -> usize {
        sample(rng, self.table.probs(s))
    }
    fn observe(&mut self, _t: &Transition) {}
    fn policy_probs(&self, s: StateId, out: &mut [f64]) {
        out.copy_from_slice(self.table.probs(s));
    }
    fn updates(&self) -> u64 {
        0
    }
    fn policy_table(&self, _game: &Game) -> PolicyTable {
        self.table.clone()
    }
    fn to_policy(&self, game: &Game, _iterations: u64, _seed: u64) -> Policy {
        Policy {
            game: game.spec().clone(),
            meta: self.origin.clone().unwrap_or_else(|| PolicyMeta {
                algorithm: self.name.clone(),
                parameters: serde_json::json!({}),
                iterations: 0,
                seed: 0,
            }),
            table: self.table.clone(),
        }
    }
}

/// The uniform random policy of `role`.
pub fn random_policy(game: &Game, role: Role) -> PolicyTable {
    PolicyTable::uniform(game, role)
}

/// The paper's fixed invader (second 2x2 simulation): wherever one of its moves reaches
/// the territory it takes that move; elsewhere (the start state s1) it plays right with
/// probability 0.8 and down with 0.2. Needs an invader with both `right` and `down`.
pub fn fixed_right_08(game: &Game) -> Result<PolicyTable, String> {
    let idx = |a| game.action_index(Role::Invader, a);
    let (Some(right), Some(down)) = (idx(Action::Right), idx(Action::Down)) else {
        return Err("fixed-0.8-right needs an invader with the actions right and down".into());
    };
    let spec = game.spec();
    Ok(PolicyTable::from_fn(game, Role::Invader, |s, p| {
        let (inv, _) = game.position(s);
        p.fill(0.0);
        let onto = spec
            .actions(Role::Invader)
            .iter()
            .position(|a| a.apply(inv, spec.width(), spec.height()) == spec.territory());
        match onto {
            Some(k) => p[k] = 1.0,
            None => {
                p[right] = 0.8;
                p[down] = 0.2;
            }
        }
    }))
}
