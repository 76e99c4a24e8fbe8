//! Worlds: the dm_env_rpc view of a match. A world is an ordinary match (listed, stored,
//! replayable like any other) plus who may use it: the connection that created it, and
//! which connection sits in each remote seat. Its name is 128 random bits, never the
//! match id, and is in no listing: knowing it is the right to join.
//!
//! The registry is one `std::sync::Mutex` held for a few map operations, never across an
//! `.await`; each use case copies what it needs out of it, then calls the match use cases.
//!
//! A world lives in the memory of the replica that created it. On a database several
//! replicas share, that replica holds a lease on a hash of the name (never the name
//! itself), and any other replica answers a request for the world `elsewhere`, naming the
//! owner's gRPC address.

use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use super::error::{AppError, ErrorCode};
use super::limits::Caller;
use super::matches::{CreateMatch, SeatRequest};
use super::{App, GameInput, random_hex};
use crate::game::{GameSpec, Role};
use crate::store::LeaseKind;

/// Worlds one connection may have created and not destroyed; each also counts as an open
/// match of its creator's address.
pub const WORLDS_PER_CONNECTION: usize = 16;

/// The lease id of world `name`: a hash, so that the store never holds the credential.
fn world_key(name: &str) -> String {
    use sha2::Digest as _;
    let digest = sha2::Sha256::digest(name.as_bytes());
    format!("w_{}", &hex::encode(digest)[..32])
}

/// One dm_env_rpc connection (one `Process` stream).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConnectionId(u64);

/// Who plays against the joining agent.
#[derive(Clone, Debug, PartialEq)]
pub enum Opponent {
    /// A server policy, by id, name or label (a label such as `minimax-q` names the
    /// preset's reference policy, as the defender when the game has one, else the invader).
    Policy(String),
    /// Another agent: both seats are open to joins.
    Remote,
}

/// A request to create a world.
#[derive(Clone, Debug)]
pub struct CreateWorld {
    /// The game.
    pub game: GameInput,
    /// The opponent.
    pub opponent: Opponent,
    /// Seed of the episodes' starts (and of the opponent's moves when `reproducible`);
    /// drawn when absent.
    pub seed: Option<u64>,
    /// Whether the opponent's moves draw from the seed too (see [`CreateMatch`]).
    pub reproducible: bool,
    /// Per-move deadline in milliseconds (the server's default when absent).
    pub move_deadline_ms: Option<u64>,
}

impl Default for CreateWorld {
    /// paper-6x6, the agent as invader against the reference Minimax-Q defender.
    fn default() -> Self {
        CreateWorld {
            game: GameInput::default(),
            opponent: Opponent::Policy("minimax-q".into()),
            seed: None,
            reproducible: false,
            move_deadline_ms: None,
        }
    }
}

/// A seat a connection joined.
#[derive(Clone, Debug)]
pub struct JoinedWorld {
    /// The world's name.
    pub world: String,
    /// Its match.
    pub match_id: String,
    /// The seat.
    pub role: Role,
    /// The seat's token (kept by the server side of the connection, never sent).
    pub token: String,
    /// The game.
    pub spec: GameSpec,
}

/// The registry of worlds.
#[derive(Default)]
pub(crate) struct Worlds {
    next: AtomicU64,
    by_name: Mutex<HashMap<String, World>>,
}

impl Worlds {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, World>> {
        // A panic while the lock is held leaves plain data behind; go on with it.
        self.by_name.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[derive(Debug)]
struct World {
    match_id: String,
    spec: GameSpec,
    creator: ConnectionId,
    /// Remote seats, by role (`None`: a server policy's seat).
    seats: [Option<WorldSeat>; 2],
    /// Counts `ResetWorld`s, so that joined agents learn of one.
    resets: u64,
    /// Every connection that has joined it: once its creator's stream has ended, one of
    /// them may reset or destroy it (after leaving it, as the protocol wants).
    members: Vec<ConnectionId>,
    /// Whether its creator's stream has ended.
    creator_gone: bool,
}

#[derive(Debug)]
struct WorldSeat {
    token: String,
    joined: Option<ConnectionId>,
}

fn slot(role: Role) -> usize {
    match role {
        Role::Invader => 0,
        Role::Defender => 1,
    }
}

const ROLES: [Role; 2] = [Role::Invader, Role::Defender];

fn world_not_found(name: &str) -> AppError {
    // The name is a credential of sorts: say only how long it was.
    AppError::not_found(
        ErrorCode::WorldNotFound,
        format!("no world has this name ({} characters)", name.len()),
    )
}

impl App {
    /// A new connection's id.
    pub fn open_world_connection(&self) -> ConnectionId {
        ConnectionId(self.inner.worlds.next.fetch_add(1, Ordering::Relaxed))
    }

    /// Creates a world (a match) for `conn`; returns its name.
    pub async fn create_world(
        &self,
        req: CreateWorld,
        conn: ConnectionId,
        caller: &Caller,
    ) -> Result<String, AppError> {
        let mine = self
            .inner
            .worlds
            .lock()
            .values()
            .filter(|w| w.creator == conn && self.inner.matches.contains(&w.match_id))
            .count();
        if mine >= WORLDS_PER_CONNECTION {
            return Err(AppError::exhausted(
                ErrorCode::TooManyMatches,
                format!(
                    "this connection holds {mine} worlds, the limit of a connection \
                     ({WORLDS_PER_CONNECTION}); destroy one first"
                ),
                std::time::Duration::from_secs(1),
            ));
        }
        let spec = req.game.resolve()?;
        let (invader, defender) = match &req.opponent {
            Opponent::Remote => (SeatRequest::Remote, SeatRequest::Remote),
            Opponent::Policy(name) => {
                // A custom game's `nash` or `random` opponent defends, as a preset's does.
                self.make_references(&[(name.as_str(), Role::Defender)], &spec, caller)
                    .await?;
                let role = self.opponent_role(name, &spec)?;
                let p = SeatRequest::Policy(name.clone());
                match role {
                    Role::Defender => (SeatRequest::Remote, p),
                    Role::Invader => (p, SeatRequest::Remote),
                }
            }
        };
        let created = self
            .create_match(
                CreateMatch {
                    game: GameInput::Spec(spec.clone()),
                    invader,
                    defender,
                    seed: req.seed,
                    reproducible: req.reproducible,
                    move_deadline_ms: req.move_deadline_ms,
                    paced: None,
                },
                caller,
            )
            .await?;
        let mut seats = [None, None];
        for (role, t) in created.seats {
            seats[slot(role)] = Some(WorldSeat {
                token: t.token,
                joined: None,
            });
        }
        let name = random_hex(16);
        // Worlds whose match ended by itself (expired, say) and were never destroyed go;
        // their match ids are copied out first, so that no two locks are held at once.
        let known: Vec<(String, String)> = self
            .inner
            .worlds
            .lock()
            .iter()
            .map(|(n, w)| (n.clone(), w.match_id.clone()))
            .collect();
        let gone: Vec<String> = known
            .into_iter()
            .filter(|(_, m)| !self.inner.matches.contains(m))
            .map(|(n, _)| n)
            .collect();
        {
            let mut worlds = self.inner.worlds.lock();
            for n in &gone {
                worlds.remove(n);
            }
            worlds.insert(
                name.clone(),
                World {
                    match_id: created.id,
                    spec,
                    creator: conn,
                    seats,
                    resets: 0,
                    members: Vec::new(),
                    creator_gone: false,
                },
            );
        }
        if self.inner.store.shared() {
            for n in &gone {
                self.release_lease(LeaseKind::World, &world_key(n)).await;
            }
            self.take_lease(LeaseKind::World, &world_key(&name)).await?;
        }
        Ok(name)
    }

    /// The answer for a world not here: `elsewhere` when another live replica holds it,
    /// else not found.
    async fn missing_world(&self, name: &str) -> AppError {
        match self.holder(LeaseKind::World, &world_key(name)).await {
            Ok(Some(owner)) => {
                let at = owner
                    .grpc
                    .clone()
                    .unwrap_or_else(|| "an address it does not advertise".into());
                AppError {
                    message: format!(
                        "this world is served by replica {} at {at} (gRPC); connect there",
                        owner.replica
                    ),
                    ..AppError::elsewhere("this world", owner)
                }
            }
            Ok(None) => world_not_found(name),
            Err(e) => e,
        }
    }

    /// The role a policy opponent plays: its own for an id or a full name; for a bare
    /// label, the defender when the game has such a policy, else the invader.
    fn opponent_role(&self, name: &str, spec: &GameSpec) -> Result<Role, AppError> {
        if let Ok(p) = self.policy(name) {
            return Ok(p.view.role);
        }
        match self.seat_policy(name, spec, Role::Defender) {
            Ok(_) => Ok(Role::Defender),
            Err(e) => self
                .seat_policy(name, spec, Role::Invader)
                .map(|_| Role::Invader)
                .map_err(|_| e),
        }
    }

    /// Seats `conn` in world `name`: in `role`, or in the free seat (the invader's when
    /// both are free).
    pub async fn join_world(
        &self,
        name: &str,
        role: Option<Role>,
        conn: ConnectionId,
    ) -> Result<(JoinedWorld, u64), AppError> {
        if !self.inner.worlds.lock().contains_key(name) {
            return Err(self.missing_world(name).await);
        }
        let mut worlds = self.inner.worlds.lock();
        let world = worlds.get_mut(name).ok_or_else(|| world_not_found(name))?;
        let free = |s: &Option<WorldSeat>| matches!(s, Some(seat) if seat.joined.is_none());
        let role = match role {
            Some(r) if free(&world.seats[slot(r)]) => r,
            Some(r) => {
                let whose = if world.seats[slot(r)].is_some() {
                    "another agent's"
                } else {
                    "a server policy's"
                };
                return Err(AppError::precondition(
                    ErrorCode::SeatTaken,
                    format!("the {r}'s seat of this world is {whose}"),
                ));
            }
            None => *ROLES
                .iter()
                .find(|&&r| free(&world.seats[slot(r)]))
                .ok_or_else(|| {
                    AppError::precondition(
                        ErrorCode::SeatTaken,
                        "every seat of this world is taken",
                    )
                })?,
        };
        let seat = world.seats[slot(role)]
            .as_mut()
            .expect("a free seat is remote");
        seat.joined = Some(conn);
        if !world.members.contains(&conn) {
            world.members.push(conn);
        }
        Ok((
            JoinedWorld {
                world: name.to_string(),
                match_id: world.match_id.clone(),
                role,
                token: seat.token.clone(),
                spec: world.spec.clone(),
            },
            world.resets,
        ))
    }

    /// The end of connection `conn`'s stream: every world it created that no connection
    /// has joined is destroyed with its match (a world another connection sits in stays,
    /// and may be destroyed by that connection).
    pub async fn connection_ended(&self, conn: ConnectionId) {
        for w in self.inner.worlds.lock().values_mut() {
            if w.creator == conn {
                w.creator_gone = true;
            }
        }
        let unjoined: Vec<String> = self
            .inner
            .worlds
            .lock()
            .iter()
            .filter(|(_, w)| {
                w.creator == conn && w.seats.iter().flatten().all(|s| s.joined.is_none())
            })
            .map(|(n, _)| n.clone())
            .collect();
        for name in unjoined {
            if let Err(e) = self.destroy_world(&name, conn).await {
                tracing::debug!(error = %e.message, "a world left by its creator could not be destroyed");
            }
        }
    }

    /// Frees the seat `conn` holds in world `name` (nothing when it holds none).
    pub fn leave_world(&self, name: &str, conn: ConnectionId) {
        if let Some(world) = self.inner.worlds.lock().get_mut(name) {
            for seat in world.seats.iter_mut().flatten() {
                if seat.joined == Some(conn) {
                    seat.joined = None;
                }
            }
        }
    }

    /// How many `ResetWorld`s world `name` has had (0 for a world that is gone).
    pub fn world_resets(&self, name: &str) -> u64 {
        self.inner.worlds.lock().get(name).map_or(0, |w| w.resets)
    }

    /// Starts a new episode of world `name` (the current one is recorded as abandoned);
    /// agents joined to it see one INTERRUPTED step.
    pub async fn reset_world(&self, name: &str, conn: ConnectionId) -> Result<u64, AppError> {
        if !self.inner.worlds.lock().contains_key(name) {
            return Err(self.missing_world(name).await);
        }
        let (match_id, token, _) = member(&self.inner.worlds.lock(), name, conn)?;
        self.reset(&match_id, Some(&token)).await?;
        let mut worlds = self.inner.worlds.lock();
        let world = worlds.get_mut(name).ok_or_else(|| world_not_found(name))?;
        world.resets += 1;
        Ok(world.resets)
    }

    /// Closes world `name` and its match, for its creator or a connection joined to it
    /// (or, once its creator's stream ended, one that was); refused while a connection is
    /// joined to it.
    pub async fn destroy_world(&self, name: &str, conn: ConnectionId) -> Result<(), AppError> {
        if !self.inner.worlds.lock().contains_key(name) {
            return Err(self.missing_world(name).await);
        }
        let (match_id, token) = {
            let mut worlds = self.inner.worlds.lock();
            let (match_id, token, in_use) = member(&worlds, name, conn)?;
            if in_use {
                return Err(AppError::precondition(
                    ErrorCode::WorldInUse,
                    "an agent is joined to this world; leave it first",
                ));
            }
            worlds.remove(name);
            (match_id, token)
        };
        if self.inner.store.shared() {
            self.release_lease(LeaseKind::World, &world_key(name)).await;
        }
        match self.close_match(&match_id, Some(&token)).await {
            Ok(_) => Ok(()),
            // A match that ended by itself (expired) leaves nothing to close.
            Err(e) if e.code == ErrorCode::MatchOver || e.code == ErrorCode::MatchNotFound => {
                Ok(())
            }
            Err(e) => Err(e),
        }
    }
}

/// The match of world `name`, a seat token to act with, and whether a connection is
/// joined, when `conn` created the world, sits in it, or (its creator gone) sat in it.
fn member(
    worlds: &HashMap<String, World>,
    name: &str,
    conn: ConnectionId,
) -> Result<(String, String, bool), AppError> {
    let world = worlds.get(name).ok_or_else(|| world_not_found(name))?;
    let joined = world.seats.iter().flatten().any(|s| s.joined == Some(conn));
    let orphan_member = world.creator_gone && world.members.contains(&conn);
    if world.creator != conn && !joined && !orphan_member {
        return Err(AppError::new(
            super::ErrorKind::PermissionDenied,
            ErrorCode::NotWorldMember,
            "only the connection that created this world, or one joined to it, may reset or destroy it",
        ));
    }
    let token = world
        .seats
        .iter()
        .flatten()
        .next()
        .expect("a world has a remote seat")
        .token
        .clone();
    let in_use = world.seats.iter().flatten().any(|s| s.joined.is_some());
    Ok((world.match_id.clone(), token, in_use))
}
