//! The policy registry: reference policies built at first start, uploads, look-ups by id
//! or name, and their exact exploitability.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use sha2::{Digest, Sha256};

use super::error::{AppError, ErrorCode};
use super::views::PolicyView;
use super::{App, game_name, now_ms};
use crate::game::{Game, GameSpec, PRESET_NAMES, Role, preset};
use crate::learn::{AnyLearner, Learner, LearnerSpec, TrainConfig, build_learner, train};
use crate::policy::{Policy, PolicyMeta, PolicyTable};
use crate::report::reproduce::wolf_spec;
use crate::store::PolicyRecord;

/// A policy the server can seat.
#[derive(Debug)]
pub struct StoredPolicy {
    /// Its description.
    pub view: PolicyView,
    /// The policy itself.
    pub policy: Policy,
}

/// Policies by id and by name (short critical sections: a std lock).
#[derive(Default)]
pub(crate) struct Registry {
    by_id: RwLock<HashMap<String, Arc<StoredPolicy>>>,
    by_name: RwLock<HashMap<String, String>>,
}

impl Registry {
    pub(crate) fn insert(&self, p: StoredPolicy) -> Arc<StoredPolicy> {
        let p = Arc::new(p);
        self.by_name
            .write()
            .expect("lock")
            .insert(p.view.name.clone(), p.view.id.clone());
        self.by_id
            .write()
            .expect("lock")
            .insert(p.view.id.clone(), p.clone());
        p
    }

    pub(crate) fn get(&self, id_or_name: &str) -> Option<Arc<StoredPolicy>> {
        let by_id = self.by_id.read().expect("lock");
        if let Some(p) = by_id.get(id_or_name) {
            return Some(p.clone());
        }
        let id = self
            .by_name
            .read()
            .expect("lock")
            .get(id_or_name)
            .cloned()?;
        by_id.get(&id).cloned()
    }

    pub(crate) fn list(&self) -> Vec<PolicyView> {
        let mut v: Vec<PolicyView> = self
            .by_id
            .read()
            .expect("lock")
            .values()
            .map(|p| p.view.clone())
            .collect();
        v.sort_by(|a, b| (a.created_at_ms, &a.name).cmp(&(b.created_at_ms, &b.name)));
        v
    }

    pub(crate) fn len(&self) -> usize {
        self.by_id.read().expect("lock").len()
    }
}

/// A stable id for a policy: from its name and content hash.
pub fn policy_id(name: &str, hash: &str) -> String {
    let mut h = Sha256::new();
    h.update(name.as_bytes());
    h.update([0]);
    h.update(hash.as_bytes());
    format!("pol_{}", &hex::encode(h.finalize())[..16])
}

/// How each reference learner is trained: self-play, seed 1, these budgets.
pub fn reference_budget(game: &str, algorithm: &str) -> u64 {
    match (game, algorithm) {
        ("paper-2x2", _) => 200_000,
        (_, "wolf-phc") => 5_000_000,
        _ => 2_000_000,
    }
}

/// The seed of every reference training run.
pub const REFERENCE_SEED: u64 = 1;

/// Builds the reference policies of one preset: `nash`, `random`, and self-play-trained
/// `minimax-q`, `wolf-phc` (the reproduction's parameters) and `q-learning`, for both roles.
pub fn reference_policies(
    preset_name: &str,
    mut progress: impl FnMut(&str),
) -> Vec<(String, Policy)> {
    let spec = preset(preset_name).expect("a preset");
    let game = Game::new(spec.clone());
    let nash = crate::solve::shapley(
        &game,
        crate::solve::SHAPLEY_TOLERANCE,
        crate::solve::SHAPLEY_MAX_SWEEPS,
    );
    let mut out = Vec::new();
    let named = |role: Role, algo: &str| format!("{preset_name}/{role}/{algo}");
    for role in Role::BOTH {
        for (algo, table) in [
            ("nash", nash.policy(role).clone()),
            ("random", PolicyTable::uniform(&game, role)),
        ] {
            let policy = Policy {
                game: spec.clone(),
                meta: PolicyMeta {
                    algorithm: algo.into(),
                    parameters: serde_json::json!({}),
                    iterations: 0,
                    seed: 0,
                },
                table,
            };
            out.push((named(role, algo), policy));
        }
    }
    for (algo, learner) in [
        (
            "minimax-q",
            LearnerSpec::new(crate::learn::Algorithm::MinimaxQ),
        ),
        ("wolf-phc", wolf_spec()),
        (
            "q-learning",
            LearnerSpec::new(crate::learn::Algorithm::QLearning),
        ),
    ] {
        let iterations = reference_budget(preset_name, algo);
        progress(&format!(
            "training {preset_name} {algo} self-play, {iterations} iterations, seed {REFERENCE_SEED}"
        ));
        let mut d =
            build_learner(&game, Role::Defender, &learner, None).expect("valid reference learner");
        let mut i =
            build_learner(&game, Role::Invader, &learner, None).expect("valid reference learner");
        let config = TrainConfig {
            iterations,
            seed: REFERENCE_SEED,
            eval_episodes: 0,
            ..TrainConfig::default()
        };
        train(&game, &mut d, &mut i, &config, &mut |_, _| {});
        for (role, l) in [(Role::Defender, &d), (Role::Invader, &i)] {
            out.push((
                named(role, algo),
                AnyLearner::to_policy(l, &game, iterations, REFERENCE_SEED),
            ));
        }
    }
    out
}

impl App {
    /// Loads stored policies; builds and stores the reference policies that are missing.
    pub(crate) async fn load_policies(&self) -> Result<(), AppError> {
        for rec in self.inner.store.list_policies().await? {
            let policy = Policy::from_json(&rec.body).map_err(|e| {
                AppError::internal(format!("stored policy {} is unreadable: {e}", rec.id))
            })?;
            self.inner.policies.insert(StoredPolicy {
                view: view_of(&rec, &policy.meta),
                policy,
            });
        }
        for name in PRESET_NAMES {
            let missing = Role::BOTH.iter().any(|r| {
                ["nash", "random", "minimax-q", "wolf-phc", "q-learning"]
                    .iter()
                    .any(|a| {
                        self.inner
                            .policies
                            .get(&format!("{name}/{r}/{a}"))
                            .is_none()
                    })
            });
            if !missing {
                continue;
            }
            tracing::info!(preset = name, "building reference policies (first start)");
            let built = tokio::task::spawn_blocking(move || {
                reference_policies(name, |line| tracing::info!(preset = name, "{line}"))
            })
            .await
            .map_err(|e| AppError::internal(format!("reference build panicked: {e}")))?;
            for (pname, policy) in built {
                if self.inner.policies.get(&pname).is_none() {
                    self.store_policy(pname, policy, true).await?;
                }
            }
        }
        tracing::info!(policies = self.inner.policies.len(), "policies ready");
        Ok(())
    }

    /// Stores a new policy under `name` and registers it.
    pub(crate) async fn store_policy(
        &self,
        name: String,
        policy: Policy,
        reference: bool,
    ) -> Result<PolicyView, AppError> {
        let hash = policy.content_hash();
        let id = policy_id(&name, &hash);
        let exploitability = self.exploitability(&policy).await;
        let rec = PolicyRecord {
            id,
            name,
            game: game_name(&policy.game),
            role: policy.table.role().name().into(),
            algorithm: policy.meta.algorithm.clone(),
            reference,
            exploitability,
            hash,
            body: policy.to_json().to_string(),
            created_at_ms: now_ms(),
        };
        self.inner.store.insert_policy(&rec).await?;
        let view = view_of(&rec, &policy.meta);
        self.inner.policies.insert(StoredPolicy {
            view: view.clone(),
            policy,
        });
        Ok(view)
    }

    async fn exploitability(&self, policy: &Policy) -> Option<f64> {
        let nash = self.nash(&policy.game).await.ok()?;
        let (game, table) = (Game::new(policy.game.clone()), policy.table.clone());
        tokio::task::spawn_blocking(move || {
            crate::solve::exploitability(&game, &nash, &table, 1e-10)
        })
        .await
        .ok()
    }

    /// Every policy's description.
    pub fn list_policies(&self) -> Vec<PolicyView> {
        self.inner.policies.list()
    }

    /// A policy by id or name.
    pub fn policy(&self, id_or_name: &str) -> Result<Arc<StoredPolicy>, AppError> {
        self.inner.policies.get(id_or_name).ok_or_else(|| {
            AppError::not_found(
                ErrorCode::PolicyNotFound,
                format!("no policy with id or name {id_or_name:?} (GET /v1/policies lists them)"),
            )
        })
    }

    /// A policy's full JSON document (`territory-policy/v1`).
    pub async fn policy_document(
        &self,
        id_or_name: &str,
    ) -> Result<(PolicyView, String), AppError> {
        let p = self.policy(id_or_name)?;
        let rec = self.inner.store.get_policy(&p.view.id).await?;
        Ok((p.view.clone(), rec.body))
    }

    /// Validates and stores an uploaded policy document under `name`.
    pub async fn upload_policy(
        &self,
        name: &str,
        document: &str,
        admin: Option<&str>,
    ) -> Result<PolicyView, AppError> {
        self.check_admin(admin)?;
        let name = name.trim();
        if name.is_empty() || name.chars().count() > 200 || name.chars().any(|c| c.is_control()) {
            return Err(AppError::invalid(
                ErrorCode::InvalidName,
                "a policy name must be 1 to 200 printable characters",
            ));
        }
        if self.inner.policies.get(name).is_some() {
            return Err(AppError::new(
                super::ErrorKind::Conflict,
                ErrorCode::PolicyExists,
                format!("a policy named {name:?} exists already"),
            ));
        }
        let policy = Policy::from_json(document).map_err(|e| {
            // A document of the wrong shape is a 400; one whose table or hash does not
            // fit its game breaks rules its schema cannot state: a 422.
            let message = e.to_string();
            use crate::game::SpecJsonError;
            use crate::policy::PolicyError;
            match e {
                PolicyError::Json(_)
                | PolicyError::Format(_)
                | PolicyError::Game(SpecJsonError::Json(_)) => {
                    AppError::invalid(ErrorCode::InvalidPolicy, message)
                }
                PolicyError::Game(SpecJsonError::Spec(s)) if !s.across_fields => {
                    AppError::invalid(ErrorCode::InvalidPolicy, message)
                }
                _ => AppError::unprocessable(ErrorCode::InvalidPolicy, message),
            }
        })?;
        let states = Game::new(policy.game.clone()).num_states();
        if states > self.inner.config.max_policy_states {
            return Err(AppError::new(
                super::ErrorKind::TooLarge,
                ErrorCode::GameTooLarge,
                format!(
                    "the policy's game has {states} positions; this server accepts at most {}",
                    self.inner.config.max_policy_states
                ),
            ));
        }
        self.store_policy(name.to_string(), policy, false).await
    }

    /// A policy able to play `role` in `spec`.
    pub(crate) fn seat_policy(
        &self,
        id_or_name: &str,
        spec: &GameSpec,
        role: Role,
    ) -> Result<Arc<StoredPolicy>, AppError> {
        // A bare label (`minimax-q`) names the preset's reference policy for the role.
        let full = format!("{}/{role}/{id_or_name}", super::game_name(spec));
        let p = match self.policy(id_or_name) {
            Err(e) if !id_or_name.contains('/') && !id_or_name.starts_with("pol_") => {
                self.policy(&full).map_err(|_| e)?
            }
            other => other?,
        };
        p.policy.check_fits(spec, role).map_err(|e| {
            AppError::unprocessable(
                ErrorCode::PolicyMismatch,
                format!("policy {:?} cannot play the {role} here: {e}", p.view.name),
            )
        })?;
        Ok(p)
    }
}

fn view_of(rec: &PolicyRecord, meta: &PolicyMeta) -> PolicyView {
    PolicyView {
        id: rec.id.clone(),
        name: rec.name.clone(),
        game: rec.game.clone(),
        role: rec.role.parse().unwrap_or(Role::Defender),
        algorithm: rec.algorithm.clone(),
        reference: rec.reference,
        exploitability: rec.exploitability,
        hash: rec.hash.clone(),
        iterations: meta.iterations,
        seed: meta.seed,
        parameters: meta.parameters.clone(),
        created_at_ms: rec.created_at_ms,
    }
}
