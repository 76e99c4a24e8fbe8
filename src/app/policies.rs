//! The policy registry: reference policies (the learned ones shipped as policy documents
//! in `references/`, embedded in the binary; `nash` and `random` built at start for the
//! presets, and on first use for any other game), uploads, look-ups by id or name, and
//! their exact exploitability from the start and over every start.
//!
//! References carry a version (`learn::references::REFERENCE_VERSION`, in each document's
//! metadata). At start, a stored reference whose content differs from the shipped one of
//! its name is an older version: it is renamed `NAME@vN` (its id, content and matches
//! stay) and the shipped one is stored under the name.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use rust_embed::RustEmbed;
use sha2::{Digest, Sha256};

use super::error::{AppError, ErrorCode, ErrorKind};
use super::limits::Caller;
use super::views::PolicyView;
use super::{App, game_name, is_custom, now_ms};
use crate::game::{Game, GameSpec, PRESET_NAMES, Role, preset};
use crate::learn::references::{Manifest, plans, read_set};
use crate::policy::{Policy, PolicyMeta, PolicyTable};
use crate::store::PolicyRecord;

pub use crate::learn::references::REFERENCE_SEED;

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

    /// Gives a registered policy a new name; its old name no longer finds it.
    fn rename(&self, id: &str, name: &str) {
        let old = self.by_id.read().expect("lock").get(id).cloned();
        if let Some(old) = old {
            self.by_name.write().expect("lock").remove(&old.view.name);
            let mut view = old.view.clone();
            view.name = name.to_string();
            self.insert(StoredPolicy {
                view,
                policy: old.policy.clone(),
            });
        }
    }

    /// A policy by id or name (one of the two locks at a time, never both).
    pub(crate) fn get(&self, id_or_name: &str) -> Option<Arc<StoredPolicy>> {
        if let Some(p) = self.by_id.read().expect("lock").get(id_or_name) {
            return Some(p.clone());
        }
        let id = self
            .by_name
            .read()
            .expect("lock")
            .get(id_or_name)
            .cloned()?;
        self.by_id.read().expect("lock").get(&id).cloned()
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

/// How many self-play iterations (from random starts) each learned reference had.
pub fn reference_budget(game: &str, algorithm: &str) -> u64 {
    plans()
        .into_iter()
        .find(|p| p.preset == game && p.label == algorithm)
        .map_or(0, |p| p.iterations)
}

/// The reference documents built by `territory references build`, embedded.
#[derive(RustEmbed)]
#[folder = "references/"]
struct ReferenceFiles;

/// The shipped reference set: its manifest and every policy it lists (names with their
/// policies), each checked against the manifest's content hash.
pub fn shipped_references() -> Result<(Manifest, Vec<(String, Policy)>), String> {
    read_set(|path| {
        ReferenceFiles::get(path)
            .ok_or_else(|| format!("references/{path} is missing from the build"))
            .and_then(|f| {
                String::from_utf8(f.data.into_owned())
                    .map_err(|e| format!("references/{path} is not UTF-8: {e}"))
            })
    })
    .map_err(|e| format!("the shipped reference set: {e}"))
}

/// The reference policies of one preset, both roles: `nash` and `random`, built here,
/// and every learned one of the shipped set. `progress` hears what is being done.
pub fn reference_policies(
    preset_name: &str,
    mut progress: impl FnMut(&str),
) -> Vec<(String, Policy)> {
    let spec = preset(preset_name).expect("a preset");
    let game = Game::new(spec.clone());
    progress(&format!("solving {preset_name}"));
    let nash = crate::solve::shapley(
        &game,
        crate::solve::SHAPLEY_TOLERANCE,
        crate::solve::SHAPLEY_MAX_SWEEPS,
    );
    let mut out = Vec::new();
    let named = |role: Role, algo: &str| format!("{preset_name}/{role}/{algo}");
    for role in Role::BOTH {
        for algo in CONSTRUCTED {
            out.push((named(role, algo), constructed(&game, &nash, role, algo)));
        }
    }
    progress(&format!("loading the shipped references of {preset_name}"));
    let (_, shipped) = shipped_references().expect("the shipped reference set is valid");
    let prefix = format!("{preset_name}/");
    out.extend(shipped.into_iter().filter(|(n, _)| n.starts_with(&prefix)));
    out
}

/// The references every game has, made rather than learned: the exact solution and the
/// uniform policy.
pub const CONSTRUCTED: [&str; 2] = ["nash", "random"];

/// The constructed reference `algo` (one of [`CONSTRUCTED`]) for `role` of `game`.
fn constructed(game: &Game, nash: &crate::solve::NashSolution, role: Role, algo: &str) -> Policy {
    let table = match algo {
        "nash" => nash.policy(role).clone(),
        _ => PolicyTable::uniform(game, role),
    };
    Policy {
        game: game.spec().clone(),
        meta: PolicyMeta {
            algorithm: algo.into(),
            parameters: serde_json::json!({}),
            iterations: 0,
            seed: 0,
        },
        table,
    }
}

/// The version of a reference document (its metadata), when it has one.
fn version_of(meta: &PolicyMeta) -> Option<u32> {
    meta.parameters["reference"]["version"]
        .as_u64()
        .map(|v| v as u32)
}

impl App {
    /// Loads stored policies; stores the reference policies that are missing, and the
    /// shipped version of each learned reference whose stored content is older (renaming
    /// the old one `NAME@vN`).
    pub(crate) async fn load_policies(&self) -> Result<(), AppError> {
        let records = self.inner.store.list_policies().await?;
        self.load_records(records).await?;
        for name in PRESET_NAMES {
            let built = tokio::task::spawn_blocking(move || {
                reference_policies(name, |line| tracing::debug!(preset = name, "{line}"))
            })
            .await
            .map_err(|e| AppError::internal(format!("reference build panicked: {e}")))?;
            for (pname, policy) in built {
                match self.inner.policies.get(&pname) {
                    Some(old) if old.view.hash == policy.content_hash() => continue,
                    Some(old) => self.retire(&old).await?,
                    None => {}
                }
                tracing::info!(policy = %pname, "storing reference policy");
                self.store_policy(pname, policy, true).await?;
            }
        }
        tracing::info!(policies = self.inner.policies.len(), "policies ready");
        Ok(())
    }

    /// Renames an older stored reference `NAME@vN` (N: its version, 1 before versions),
    /// with a further `-K` when that name is taken.
    async fn retire(&self, old: &StoredPolicy) -> Result<(), AppError> {
        let version = version_of(&old.policy.meta).unwrap_or(1);
        let base = format!("{}@v{version}", old.view.name);
        let mut name = base.clone();
        let mut k = 2;
        while self.inner.policies.get(&name).is_some() {
            name = format!("{base}-{k}");
            k += 1;
        }
        tracing::info!(policy = %old.view.name, renamed = %name, "keeping an older reference under a new name");
        self.inner.store.rename_policy(&old.view.id, &name).await?;
        self.inner.policies.rename(&old.view.id, &name);
        Ok(())
    }

    /// Exploitability over every start of each policy (`None` where the game is too large
    /// to solve), in order.
    async fn all_starts_exploitability(&self, policies: Vec<Policy>) -> Vec<Option<f64>> {
        let mut solutions = Vec::with_capacity(policies.len());
        for p in &policies {
            solutions.push(self.nash(&p.game).await.ok());
        }
        tokio::task::spawn_blocking(move || {
            policies
                .iter()
                .zip(solutions)
                .map(|(p, nash)| {
                    let nash = nash?;
                    let game = Game::new(p.game.clone());
                    Some(
                        crate::solve::exploitability_both(
                            &game,
                            &nash,
                            &p.table,
                            crate::solve::SHAPLEY_TOLERANCE,
                        )
                        .1,
                    )
                })
                .collect()
        })
        .await
        .unwrap_or_default()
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
        let (exploitability, all_starts) = match self.exploitability(&policy).await {
            Some((start, all)) => (Some(start), Some(all)),
            None => (None, None),
        };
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
        let view = view_of(&rec, &policy.meta, all_starts);
        self.inner.policies.insert(StoredPolicy {
            view: view.clone(),
            policy,
        });
        Ok(view)
    }

    /// Stores a policy whose name is its unique key (a training's or a tournament entrant's
    /// result): when a policy of that name is stored already (by a runner of the same work
    /// that lost its lease, which computed the same policy from the same seed), that one is
    /// kept; its id either way. A stored one of other content is a conflict.
    pub(crate) async fn store_policy_once(
        &self,
        name: String,
        policy: Policy,
    ) -> Result<String, AppError> {
        self.store_once(name, policy, false).await
    }

    /// [`App::store_policy_once`], as a reference or not.
    async fn store_once(
        &self,
        name: String,
        policy: Policy,
        reference: bool,
    ) -> Result<String, AppError> {
        let hash = policy.content_hash();
        match self.store_policy(name.clone(), policy, reference).await {
            Ok(view) => Ok(view.id),
            Err(e) if e.kind == ErrorKind::Conflict => {
                let rec = self.inner.store.get_policy_by_name(&name).await?;
                if rec.hash != hash {
                    return Err(AppError::internal(format!(
                        "policy {name:?} is stored with other content than this run's"
                    )));
                }
                self.load_records(vec![rec.clone()]).await?;
                Ok(rec.id)
            }
            Err(e) => Err(e),
        }
    }

    /// Loads the stored policies this process does not know yet (stored by another replica).
    pub(crate) async fn refresh_policies(&self) -> Result<usize, AppError> {
        let records: Vec<PolicyRecord> = self
            .inner
            .store
            .list_policies()
            .await?
            .into_iter()
            .filter(|r| self.inner.policies.get(&r.id).is_none())
            .collect();
        let n = records.len();
        self.load_records(records).await?;
        Ok(n)
    }

    /// Puts stored policies in the registry.
    async fn load_records(&self, records: Vec<PolicyRecord>) -> Result<(), AppError> {
        let mut loaded = Vec::with_capacity(records.len());
        for rec in records {
            let policy = Policy::from_json(&rec.body).map_err(|e| {
                AppError::internal(format!("stored policy {} is unreadable: {e}", rec.id))
            })?;
            loaded.push((rec, policy));
        }
        // The exploitability over every start is not stored: it is computed here, once per
        // policy, on the blocking pool (a few milliseconds each on the presets).
        let all_starts = self
            .all_starts_exploitability(loaded.iter().map(|(_, p)| p.clone()).collect())
            .await;
        for ((rec, policy), all) in loaded.into_iter().zip(all_starts) {
            self.inner.policies.insert(StoredPolicy {
                view: view_of(&rec, &policy.meta, all),
                policy,
            });
        }
        Ok(())
    }

    /// Exploitability from the start and over every start, when the game can be solved.
    async fn exploitability(&self, policy: &Policy) -> Option<(f64, f64)> {
        let nash = self.nash(&policy.game).await.ok()?;
        let (game, table) = (Game::new(policy.game.clone()), policy.table.clone());
        tokio::task::spawn_blocking(move || {
            crate::solve::exploitability_both(&game, &nash, &table, crate::solve::SHAPLEY_TOLERANCE)
        })
        .await
        .ok()
    }

    /// Every policy's description.
    pub fn list_policies(&self) -> Vec<PolicyView> {
        self.inner.policies.list()
    }

    /// A policy by id or name.
    ///
    /// A bare label (`minimax-q`) names a reference policy only where the game and the
    /// seat are known (a match's seat, a tournament entrant); here it is not found, and
    /// the error lists the full names it stands for.
    pub fn policy(&self, id_or_name: &str) -> Result<Arc<StoredPolicy>, AppError> {
        self.inner.policies.get(id_or_name).ok_or_else(|| {
            let full: Vec<String> = if id_or_name.contains('/') {
                Vec::new()
            } else {
                self.references_labelled(id_or_name)
            };
            let message = if full.is_empty() {
                format!("no policy with id or name {id_or_name:?} (GET /v1/policies lists them)")
            } else {
                format!(
                    "no policy with id or name {id_or_name:?}: a bare label names a reference \
                     policy only where the game and seat are known (a match seat, a tournament \
                     entrant); here give its full name, one of {}",
                    full.join(", ")
                )
            };
            AppError::not_found(ErrorCode::PolicyNotFound, message)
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

    /// Makes the constructed references ([`CONSTRUCTED`]) of a custom game that `wanted`
    /// names (a label and the role it would play), as the presets' are made at start:
    /// solved (a new solve counts against `caller`'s solves a minute; the uniform policy
    /// needs the solution for its exploitability), stored and listed under
    /// [`reference_game`]`/ROLE/LABEL`, and from then on found by [`App::seat_policy`].
    pub(crate) async fn make_references(
        &self,
        wanted: &[(&str, Role)],
        spec: &GameSpec,
        caller: &Caller,
    ) -> Result<(), AppError> {
        if !is_custom(spec) {
            return Ok(());
        }
        for &(label, role) in wanted {
            let Some(algo) = CONSTRUCTED.into_iter().find(|c| *c == label) else {
                continue;
            };
            let name = format!("{}/{role}/{algo}", reference_game(spec));
            if self.inner.policies.get(&name).is_some() {
                continue;
            }
            let nash = self.nash_for(spec, caller).await?;
            let policy = constructed(&Game::new(spec.clone()), &nash, role, algo);
            self.store_once(name, policy, true).await?;
        }
        Ok(())
    }

    /// The full names of the references whose label (the last part) is `label`.
    fn references_labelled(&self, label: &str) -> Vec<String> {
        let suffix = format!("/{label}");
        self.inner
            .policies
            .list()
            .into_iter()
            .filter(|p| p.reference && p.name.ends_with(&suffix))
            .map(|p| p.name)
            .collect()
    }

    /// Whether `label` is the label of a learned reference (`minimax-q`).
    fn is_learned_label(&self, label: &str) -> bool {
        !CONSTRUCTED.contains(&label) && !self.references_labelled(label).is_empty()
    }

    /// A policy able to play `role` in `spec`.
    pub(crate) fn seat_policy(
        &self,
        id_or_name: &str,
        spec: &GameSpec,
        role: Role,
    ) -> Result<Arc<StoredPolicy>, AppError> {
        // A bare label (`minimax-q`) names the game's reference policy for the role.
        let full = format!("{}/{role}/{id_or_name}", reference_game(spec));
        let p = match self.policy(id_or_name) {
            Err(e) if !id_or_name.contains('/') && !id_or_name.starts_with("pol_") => {
                self.policy(&full).map_err(|_| {
                    if is_custom(spec) && self.is_learned_label(id_or_name) {
                        AppError::not_found(
                            ErrorCode::PolicyNotFound,
                            format!(
                                "no reference {id_or_name:?} exists for this custom game: \
                                 the learned references are trained for the presets only \
                                 (GET /v1/presets), while `nash` and `random` exist for every \
                                 game; for a {id_or_name} on this game, enter a learner entrant \
                                 in a tournament ({{\"learner\": {{\"algorithm\": \
                                 \"{id_or_name}\"}}}}, or `train:{id_or_name}@N` in \
                                 `territory tournament`), train one (POST /v1/trainings), or \
                                 upload a policy (POST /v1/policies)"
                            ),
                        )
                    } else {
                        e
                    }
                })?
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

/// The game part of a reference policy's name: the preset's name, or for any other game
/// `custom-` and 12 hex digits of a SHA-256 of its rules, so that each custom game's
/// references have names of their own.
pub fn reference_game(spec: &GameSpec) -> String {
    if is_custom(spec) {
        let digest = Sha256::digest(spec.to_json().to_string().as_bytes());
        format!("custom-{}", &hex::encode(digest)[..12])
    } else {
        game_name(spec)
    }
}

fn view_of(rec: &PolicyRecord, meta: &PolicyMeta, all_starts: Option<f64>) -> PolicyView {
    let text = |v: &serde_json::Value| v.as_str().map(str::to_string);
    PolicyView {
        id: rec.id.clone(),
        name: rec.name.clone(),
        game: rec.game.clone(),
        role: rec.role.parse().unwrap_or(Role::Defender),
        algorithm: rec.algorithm.clone(),
        reference: rec.reference,
        exploitability: rec.exploitability,
        exploitability_all_starts: all_starts,
        starts: text(&meta.parameters["training"]["starts"]),
        reference_version: version_of(meta),
        note: text(&meta.parameters["reference"]["note"]),
        hash: rec.hash.clone(),
        iterations: meta.iterations,
        seed: meta.seed,
        parameters: meta.parameters.clone(),
        created_at_ms: rec.created_at_ms,
    }
}
