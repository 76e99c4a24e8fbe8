//! The reference policies the server seats: for each preset and learner, how it is trained
//! (self-play, random starts, a budget and a seed), the figures it must reach, and the
//! build itself, pure and deterministic (the same plan gives the same content hashes).
//!
//! `territory references build` writes what [`build`] returns as policy documents with a
//! manifest; the server loads those at start (`app::policies`).

use serde::{Deserialize, Serialize};

use super::{LearnerSpec, TrainConfig, build_learner, train, trained_policy};
use crate::game::{Game, Role, preset};
use crate::policy::Policy;
use crate::solve::{
    NashSolution, SHAPLEY_MAX_SWEEPS, SHAPLEY_TOLERANCE, exploitability_both, shapley,
};

/// The version of the reference set. A database holding references of an older version
/// gets these at start; the old ones stay, renamed `NAME@vN`. Version 1 was trained at
/// first start, from the preset's start only.
pub const REFERENCE_VERSION: u32 = 2;

/// The seed of every reference training run.
pub const REFERENCE_SEED: u64 = 1;

/// How one learner's references (both roles) of one preset are trained.
#[derive(Clone, Debug)]
pub struct ReferencePlan {
    /// The preset.
    pub preset: &'static str,
    /// The label in the policy's name (`paper-6x6/defender/<label>`): the algorithm's name.
    pub label: &'static str,
    /// The learner, with its default parameters.
    pub learner: LearnerSpec,
    /// Self-play iterations, with random starts.
    pub iterations: u64,
}

/// The figures a reference of `preset` must reach in both roles (discounted defender
/// reward): exploitability from the preset's start, and over every start.
pub fn targets(preset: &str) -> (f64, f64) {
    match preset {
        "paper-2x2" => (0.01, 0.01),
        _ => (0.05, 0.1),
    }
}

/// Every reference learned by self-play, with its budget. Budgets: enough for the
/// learner's curve (NashConv over every start, measured exactly) to have flattened on the
/// preset; the figures each reaches are in the manifest and the policy listing.
pub fn plans() -> Vec<ReferencePlan> {
    let spec = |s: &str| s.parse::<LearnerSpec>().expect("a valid reference learner");
    let mut out = Vec::new();
    for (preset, budgets) in [
        (
            "paper-2x2",
            [
                ("minimax-q", 200_000),
                ("wolf-phc", 20_000_000),
                ("q-learning", 200_000),
                ("nash-q", 200_000),
                ("smooth-fp", 4_000_000),
                ("model-based", 200_000),
            ],
        ),
        (
            "paper-6x6",
            [
                ("minimax-q", 2_000_000),
                ("wolf-phc", 50_000_000),
                ("q-learning", 4_000_000),
                ("nash-q", 1_000_000),
                ("smooth-fp", 20_000_000),
                ("model-based", 1_000_000),
            ],
        ),
    ] {
        for (label, iterations) in budgets {
            out.push(ReferencePlan {
                preset,
                label,
                learner: spec(label),
                iterations,
            });
        }
    }
    out
}

/// A built reference: its name, the policy, and its figures.
#[derive(Clone, Debug)]
pub struct BuiltReference {
    /// `PRESET/ROLE/LABEL`.
    pub name: String,
    /// The policy (made for the preset, trained from every start).
    pub policy: Policy,
    /// Its exact figures.
    pub figures: Figures,
}

/// A reference's exact exploitability and whether it meets its targets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    /// From the preset's start.
    pub exploitability: f64,
    /// Over every valid start, each equally likely.
    pub exploitability_all_starts: f64,
    /// Why it misses a target (with the figure), or `None` when it meets both.
    pub note: Option<String>,
}

/// Why a learner's policies stop short of equilibrium, in a sentence.
fn cause(label: &str) -> &'static str {
    match label {
        "q-learning" => {
            "independent Q-learning plays a greedy, pure policy and treats the opponent as part of the game, so it cannot play the mixed equilibrium of the states that have one"
        }
        "wolf-phc" => {
            "WoLF-PHC's current policy circles the mixed equilibria of the states that have one (matching-pennies states at the territory) instead of settling on them"
        }
        "smooth-fp" => {
            "smooth fictitious play's average play approaches mixed equilibria slowly, and its belief includes the opponent's exploration"
        }
        _ => "the budget ends before it settles",
    }
}

/// The exact figures of a policy of `preset` and the note that explains a missed target.
pub fn figures(
    game: &Game,
    nash: &NashSolution,
    preset: &str,
    label: &str,
    policy: &Policy,
) -> Figures {
    let (from_start, all) = exploitability_both(game, nash, &policy.table, SHAPLEY_TOLERANCE);
    let (t_start, t_all) = targets(preset);
    let mut missed = Vec::new();
    if from_start > t_start {
        missed.push(format!("{from_start:.4} from the start (target {t_start})"));
    }
    if all > t_all {
        missed.push(format!("{all:.4} over all starts (target {t_all})"));
    }
    let note = (!missed.is_empty())
        .then(|| format!("exploitability {}: {}", missed.join(", "), cause(label)));
    Figures {
        exploitability: from_start,
        exploitability_all_starts: all,
        note,
    }
}

/// The training configuration of a plan: self-play from random starts, no tests.
pub fn config(plan: &ReferencePlan) -> TrainConfig {
    TrainConfig {
        iterations: plan.iterations,
        seed: REFERENCE_SEED,
        random_starts: true,
        eval_episodes: 0,
        ..TrainConfig::default()
    }
}

/// Trains one plan in self-play and returns both roles' references with their figures.
pub fn build(plan: &ReferencePlan, nash: &NashSolution) -> Result<[BuiltReference; 2], String> {
    let game = Game::new(preset(plan.preset).ok_or_else(|| format!("no preset {}", plan.preset))?);
    let make =
        |role| build_learner(&game, role, &plan.learner, Some(nash)).map_err(|e| e.to_string());
    let (mut d, mut i) = (make(Role::Defender)?, make(Role::Invader)?);
    let config = config(plan);
    train(&game, &mut d, &mut i, &config, &mut |_, _| {});
    let one = |role: Role, learner: &dyn super::Learner| {
        let policy = trained_policy(learner, &game, &config);
        let figures = figures(&game, nash, plan.preset, plan.label, &policy);
        BuiltReference {
            name: format!("{}/{role}/{}", plan.preset, plan.label),
            policy,
            figures,
        }
    };
    Ok([one(Role::Defender, &d), one(Role::Invader, &i)])
}

/// The exact solution of a preset, as the references are judged against it.
pub fn solve_preset(name: &str) -> Option<(Game, NashSolution)> {
    let game = Game::new(preset(name)?);
    let nash = shapley(&game, SHAPLEY_TOLERANCE, SHAPLEY_MAX_SWEEPS);
    Some((game, nash))
}

/// The index of a reference set on disk (`references/manifest.json`): what each document
/// is, its content hash and its figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The reference version ([`REFERENCE_VERSION`] when built by this code).
    pub version: u32,
    /// The command that wrote it.
    pub built_by: String,
    /// Every learned reference.
    pub policies: Vec<ManifestEntry>,
}

/// One document of a reference set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestEntry {
    /// `PRESET/ROLE/LABEL`.
    pub name: String,
    /// The document's path, relative to the manifest.
    pub file: String,
    /// Its content hash (`sha256:...`).
    pub hash: String,
    /// Self-play iterations, from random starts.
    pub iterations: u64,
    /// Exploitability from the preset's start.
    pub exploitability: f64,
    /// Exploitability over every start.
    pub exploitability_all_starts: f64,
    /// Why it misses a target, when it does.
    pub note: Option<String>,
}

/// The document path of a reference inside a set: `PRESET/ROLE/LABEL.json`.
pub fn file_of(name: &str) -> String {
    format!("{name}.json")
}

/// Writes the reference's version, targets and note into its document's metadata (under
/// the parameters' key `reference`; metadata is not part of the content hash).
pub fn annotate(built: &mut BuiltReference, preset: &str) {
    let (t_start, t_all) = targets(preset);
    if let serde_json::Value::Object(map) = &mut built.policy.meta.parameters {
        map.insert(
            "reference".into(),
            serde_json::json!({
                "version": REFERENCE_VERSION,
                "targets": {"exploitability": t_start, "exploitability_all_starts": t_all},
                "note": built.figures.note,
            }),
        );
    }
}

/// Reads a reference set through `read` (a document's text by its path relative to the
/// manifest): the manifest and every policy it lists, with its name, each checked against
/// the manifest's content hash.
pub fn read_set(
    read: impl Fn(&str) -> Result<String, String>,
) -> Result<(Manifest, Vec<(String, Policy)>), String> {
    let manifest: Manifest =
        serde_json::from_str(&read("manifest.json")?).map_err(|e| format!("manifest.json: {e}"))?;
    let mut out = Vec::new();
    for e in &manifest.policies {
        let policy =
            Policy::from_json(&read(&e.file)?).map_err(|err| format!("{}: {err}", e.file))?;
        let hash = policy.content_hash();
        if hash != e.hash {
            return Err(format!(
                "{}: content hash {hash} differs from the manifest's {}",
                e.file, e.hash
            ));
        }
        out.push((e.name.clone(), policy));
    }
    Ok((manifest, out))
}
