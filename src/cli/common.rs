//! What the commands share: choosing a game, naming a player, errors.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::game::{Game, GameSpec, Role, preset_or_err};
use crate::learn::{AnyLearner, Fixed, LearnerSpec, build_learner};
use crate::policy::Policy;
use crate::solve::NashSolution;

/// The address `serve` listens on for REST by default, and the one the commands that talk
/// to a server reach it at (as `http://` + this).
pub const DEFAULT_HTTP: &str = "127.0.0.1:8080";

/// The address `serve` listens on for gRPC by default, and the one the commands that talk
/// to a server reach it at.
pub const DEFAULT_GRPC: &str = "127.0.0.1:50051";

/// A command's failure, printed as one line: `error: <message>`.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CliError(pub String);

impl CliError {
    /// A failure with this message.
    pub fn new(message: impl Into<String>) -> CliError {
        CliError(message.into())
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError(e.to_string())
    }
}

/// Which game to play: a preset or a JSON spec file.
#[derive(Debug, Clone, Args)]
#[group(required = true, multiple = false)]
pub struct GameArgs {
    /// A preset: paper-2x2 or paper-6x6.
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// A game spec in JSON (fields as in the README; omitted ones take their defaults).
    #[arg(long, value_name = "FILE")]
    pub game: Option<PathBuf>,
}

impl GameArgs {
    /// The chosen spec, and a short name for it.
    pub fn spec(&self) -> Result<(GameSpec, String), CliError> {
        if let Some(name) = &self.preset {
            return Ok((preset_or_err(name).map_err(CliError)?, name.clone()));
        }
        let path = self
            .game
            .as_ref()
            .expect("clap requires one of --preset and --game");
        let text = read(path)?;
        let spec =
            GameSpec::from_json(&text).map_err(|e| CliError(format!("{}: {e}", path.display())))?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok((spec, name))
    }
}

/// Reads a file, with its name in the error.
pub fn read(path: &Path) -> Result<String, CliError> {
    std::fs::read_to_string(path)
        .map_err(|e| CliError(format!("cannot read {}: {e}", path.display())))
}

/// Writes a file, with its name in the error.
pub fn write(path: &Path, contents: impl AsRef<[u8]>) -> Result<(), CliError> {
    std::fs::write(path, contents)
        .map_err(|e| CliError(format!("cannot write {}: {e}", path.display())))
}

/// Loads a policy file and checks it can play `role` in `spec`.
pub fn load_policy(path: &Path, spec: &GameSpec, role: Role) -> Result<Policy, CliError> {
    let text = read(path)?;
    let policy =
        Policy::from_json(&text).map_err(|e| CliError(format!("{}: {e}", path.display())))?;
    policy
        .check_fits(spec, role)
        .map_err(|e| CliError(format!("{}: {e}", path.display())))?;
    Ok(policy)
}

/// A player named on the command line: an algorithm (`ALGO[:key=value,...]`) or, when
/// the name ends in `.json` or is an existing file, a fixed policy from that file.
pub fn player(
    name: &str,
    game: &Game,
    role: Role,
    nash: Option<&NashSolution>,
) -> Result<AnyLearner, CliError> {
    let path = Path::new(name);
    if name.ends_with(".json") || name.contains('/') || path.is_file() {
        let policy = load_policy(path, game.spec(), role)?;
        return Ok(AnyLearner::Fixed(Fixed::from_policy(policy)));
    }
    let spec: LearnerSpec = name
        .parse()
        .map_err(|e| CliError(format!("--{role}: {e}")))?;
    build_learner(game, role, &spec, nash).map_err(|e| CliError(format!("--{role}: {e}")))
}
