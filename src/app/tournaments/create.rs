//! Creating a tournament: the request is checked against the server's limits and every
//! entrant is resolved (policies found and fitted to the game, learners built once), so
//! that a tournament that starts can be played; then it is stored and launched.

use std::collections::HashSet;
use std::time::Duration;

use super::stored::{Spec, StoredEntrant};
use super::{EntrantKind, TournamentRequest};
use crate::app::error::{AppError, ErrorCode, ErrorKind};
use crate::app::limits::{Caller, Held};
use crate::app::views::{CreatedEntrant, CreatedTournament, PerRole};
use crate::app::{App, Now, defaults, game_name, random_seed, tokens};
use crate::game::{Game, Role};
use crate::states::TournamentStatus;
use crate::store::LeaseKind;

/// Whether a name may name an entrant.
fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

impl App {
    /// Validates, stores and starts a tournament for `caller` (whose running tournaments
    /// count against its address's limit).
    pub async fn create_tournament(
        &self,
        req: TournamentRequest,
        admin: Option<&str>,
        caller: &Caller,
    ) -> Result<CreatedTournament, AppError> {
        self.check_admin(admin)?;
        if !self.is_ready() {
            return Err(AppError::not_ready());
        }
        let cfg = &self.inner.config;
        let spec = req.game.resolve()?;
        let game = Game::new(spec.clone());
        let n = req.entrants.len();
        if n < 2 {
            return Err(AppError::invalid(
                ErrorCode::TooFewEntrants,
                format!("a tournament needs at least two entrants, got {n}"),
            ));
        }
        if n > cfg.max_tournament_entrants {
            return Err(AppError::invalid(
                ErrorCode::TooManyEntrants,
                format!(
                    "this server runs tournaments of at most {} entrants, got {n}",
                    cfg.max_tournament_entrants
                ),
            ));
        }
        let episodes = req.episodes.unwrap_or(defaults::TOURNAMENT_EPISODES);
        if episodes == 0 || episodes > cfg.max_tournament_episodes {
            return Err(AppError::invalid(
                ErrorCode::InvalidEpisodes,
                format!(
                    "episodes must be between 1 and {} per pairing, got {episodes}",
                    cfg.max_tournament_episodes
                ),
            ));
        }
        let pairings = (n * (n - 1)) as u64;
        if pairings * u64::from(episodes) > cfg.max_tournament_total_episodes {
            return Err(AppError::unprocessable(
                ErrorCode::TournamentTooLarge,
                format!(
                    "{pairings} pairings of {} episodes exceed this server's {} episodes a tournament",
                    episodes, cfg.max_tournament_total_episodes
                ),
            ));
        }
        if game.num_states() > cfg.max_policy_states {
            return Err(AppError::new(
                ErrorKind::TooLarge,
                ErrorCode::GameTooLarge,
                format!(
                    "the grid has {} positions; this server plays at most {}",
                    game.num_states(),
                    cfg.max_policy_states
                ),
            ));
        }
        let deadline = req
            .move_deadline_ms
            .unwrap_or(cfg.default_move_deadline.as_millis() as u64);
        if deadline == 0 || Duration::from_millis(deadline) > cfg.max_move_deadline {
            return Err(AppError::invalid(
                ErrorCode::InvalidDeadline,
                format!(
                    "move_deadline_ms must be between 1 and {}, got {deadline}",
                    cfg.max_move_deadline.as_millis()
                ),
            ));
        }
        let grace = req
            .grace_ms
            .unwrap_or(cfg.tournament_grace.as_millis() as u64);
        if grace > MAX_GRACE_MS {
            return Err(AppError::invalid(
                ErrorCode::InvalidGrace,
                format!("grace_ms must be at most {MAX_GRACE_MS} (an hour), got {grace}"),
            ));
        }
        let running = self.inner.tournaments.running();
        if running >= cfg.max_running_tournaments {
            return Err(AppError::exhausted(
                ErrorCode::TooManyTournaments,
                format!("{running} tournaments are running, the limit of this server; retry later"),
                Duration::from_secs(10),
            ));
        }
        let need_nash = req.entrants.iter().any(|(_, k)| {
            matches!(k, EntrantKind::Learner { learner, .. } if learner.algorithm == crate::learn::Algorithm::Nash)
        });
        let nash = if need_nash {
            Some(self.nash_for(&spec, caller).await?)
        } else {
            None
        };
        let labels: Vec<_> = req
            .entrants
            .iter()
            .flat_map(|(_, kind)| match kind {
                EntrantKind::Policies { defender, invader } => vec![
                    (defender.as_str(), Role::Defender),
                    (invader.as_str(), Role::Invader),
                ],
                _ => Vec::new(),
            })
            .collect();
        self.make_references(&labels, &spec, caller).await?;
        let id = format!("tr_{}", crate::app::random_hex(8));
        let now = Now::read();
        let mut names = HashSet::new();
        let mut entrants = Vec::with_capacity(n);
        let mut created = Vec::with_capacity(n);
        let mut issued = Vec::new();
        for (name, kind) in req.entrants {
            if !valid_name(&name) {
                return Err(AppError::invalid(
                    ErrorCode::InvalidEntrant,
                    format!("entrant name {name:?}: 1 to 64 letters, digits, '-', '_' or '.'"),
                ));
            }
            if !names.insert(name.clone()) {
                return Err(AppError::unprocessable(
                    ErrorCode::DuplicateEntrant,
                    format!("two entrants are named {name:?}"),
                ));
            }
            let policy = |p: &str, role: Role| -> Result<String, AppError> {
                self.seat_policy(p, &spec, role)
                    .map(|sp| sp.view.id.clone())
                    .map_err(|e| {
                        AppError::new(e.kind, e.code, format!("entrant {name:?}: {}", e.message))
                    })
            };
            let kind = match kind {
                EntrantKind::Policies { defender, invader } => EntrantKind::Policies {
                    defender: policy(&defender, Role::Defender)?,
                    invader: policy(&invader, Role::Invader)?,
                },
                EntrantKind::Learner {
                    learner,
                    iterations,
                    opponent,
                } => {
                    if !learner.algorithm.learns() {
                        return Err(AppError::unprocessable(
                            ErrorCode::InvalidLearner,
                            format!(
                                "entrant {name:?}: {} does not learn; enter it as a policy",
                                learner.algorithm.name()
                            ),
                        ));
                    }
                    if iterations == 0 || iterations > cfg.max_tournament_training_iterations {
                        return Err(AppError::invalid(
                            ErrorCode::InvalidIterations,
                            format!(
                                "entrant {name:?}: iterations must be between 1 and {}, got {iterations}",
                                cfg.max_tournament_training_iterations
                            ),
                        ));
                    }
                    for role in Role::BOTH {
                        crate::learn::build_learner(&game, role, &learner, nash.as_deref())
                            .map_err(|e| {
                                AppError::unprocessable(
                                    ErrorCode::InvalidLearner,
                                    format!("entrant {name:?}: {e}"),
                                )
                            })?;
                    }
                    let opponent = match opponent {
                        None => None,
                        Some(o) => Some(PerRole {
                            defender: policy(&o.defender, Role::Defender)?,
                            invader: policy(&o.invader, Role::Invader)?,
                        }),
                    };
                    EntrantKind::Learner {
                        learner,
                        iterations,
                        opponent,
                    }
                }
                EntrantKind::Remote => EntrantKind::Remote,
            };
            let token = matches!(kind, EntrantKind::Remote).then(tokens::issue);
            if let Some((_, hash)) = &token {
                issued.push(tokens::record(hash, &id, now.unix_ms));
            }
            created.push(CreatedEntrant {
                name: name.clone(),
                kind: kind.name(),
                token: token.as_ref().map(|(t, _)| t.clone()),
            });
            entrants.push(StoredEntrant {
                name,
                kind,
                token_hash: token.map(|(_, h)| hex::encode(h)),
            });
        }
        let permit = self.inner.limiter.acquire(
            Held::Tournament,
            caller,
            cfg.limits.tournaments_per_address,
            None,
        )?;
        let seed = req.seed.unwrap_or_else(random_seed);
        let (owner_token, owner_hash) = tokens::issue();
        issued.push(tokens::record(&owner_hash, &id, now.unix_ms));
        let stored = Spec {
            game: spec.to_json(),
            game_name: game_name(&spec),
            episodes,
            seed,
            move_deadline_ms: deadline,
            grace_ms: grace,
            entrants,
            owner_token_hash: Some(hex::encode(owner_hash)),
        };
        let live = self.live_tournament(id.clone(), stored, now.unix_ms, None, Some(permit))?;
        self.inner.store.insert_tokens(&issued).await?;
        // Its lease first: no other replica claims it between its insert and its start.
        self.take_lease(LeaseKind::Tournament, &id).await?;
        self.inner.store.upsert_tournament(&live.record()).await?;
        self.launch(live);
        Ok(CreatedTournament {
            id,
            status: TournamentStatus::Pending,
            entrants: created,
            owner_token,
        })
    }
}

/// The longest grace period a tournament may set: an hour.
pub const MAX_GRACE_MS: u64 = 3_600_000;
