//! Playing a tournament: its preparation on the blocking pool, then a loop that runs what
//! the [`Schedule`] decides (queued server-side pairings, a remote entrant's match, a
//! forfeit) and wakes when a pairing ends, an entrant connects or leaves, a grace period
//! runs out, or the tournament is cancelled.
//!
//! A pairing of two server-side entrants is queued for any replica to play
//! ([`super::work`]), which stores it with its match and episodes in one transaction. A pairing with a remote entrant is a paced match
//! ([`crate::app::Paced`]): the server enforces every deadline, starts each episode, and
//! ends the match after the tournament's episodes. A pairing whose task fails is stored as
//! failed and counts for no one; only a server stop ends the loop early (the tournament
//! resumes at the next start).

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Instant;

use tokio::sync::mpsc;
use tokio::task::JoinSet;

use super::schedule::{Decision, Schedule};
use super::stored::Prepared;
use super::{EntrantKind, Live, TournamentEvent};
use crate::app::error::{AppError, ErrorCode, ErrorKind};
use crate::app::limits::Caller;
use crate::app::matches::{CreateMatch, Paced, SeatRequest};
use crate::app::views::{Assignment, PerRole};
use crate::app::{App, GameInput, Now, StoredPolicy};
use crate::game::Role;
use crate::states::{EpisodeOutcome, MatchStatus, TournamentStatus};
use crate::store::PairingRecord;
use crate::tournament::prepare::{Plan, PrepareError, nash_threshold, prepare};
use crate::tournament::{Pairing, PairingResult, pairing_seed};

impl App {
    /// Prepares (once) and plays a tournament to its end; returns its final status.
    pub(super) async fn run_tournament(
        &self,
        live: &Arc<Live>,
    ) -> Result<TournamentStatus, AppError> {
        if live.lock().prepared.is_none() {
            let Some(prepared) = self.prepare(live).await? else {
                return Ok(TournamentStatus::Cancelled);
            };
            live.lock().prepared = Some(prepared);
        }
        if live.cancelled() {
            return Ok(TournamentStatus::Cancelled);
        }
        {
            let mut st = live.lock();
            if st.status != TournamentStatus::Cancelling {
                st.status = TournamentStatus::Running;
            }
            st.presence.start_play(Instant::now());
        }
        let me = self.replica_id().to_string();
        if !self
            .inner
            .store
            .upsert_tournament_leased(&live.record(), &me)
            .await?
        {
            live.lost.store(true, std::sync::atomic::Ordering::SeqCst);
            return Ok(TournamentStatus::Cancelled);
        }
        live.publish(true);
        self.play(live).await
    }

    /// Trains learner entrants, finds every policy, computes exploitability and the Nash
    /// threshold; `None` when the tournament was cancelled meanwhile.
    async fn prepare(&self, live: &Arc<Live>) -> Result<Option<Prepared>, AppError> {
        let spec = live.game.spec().clone();
        let nash = self.nash(&spec).await?;
        let named = |name: &str, role: Role| format!("tournaments/{}/{name}/{role}", live.id);
        let tables = |ids: [&str; 2]| -> Result<[crate::policy::PolicyTable; 2], AppError> {
            Ok([
                self.policy(ids[0])?.policy.table.clone(),
                self.policy(ids[1])?.policy.table.clone(),
            ])
        };
        let mut plans = Vec::with_capacity(live.spec.entrants.len());
        // Ids of the policies each server-side entrant plays, where they are known now.
        let mut ids: Vec<Option<PerRole<String>>> = Vec::with_capacity(plans.capacity());
        for e in &live.spec.entrants {
            let (plan, known) = match &e.kind {
                EntrantKind::Remote => (Plan::Remote, None),
                EntrantKind::Policies { defender, invader } => (
                    Plan::Fixed(tables([defender, invader])?),
                    Some(PerRole {
                        defender: defender.clone(),
                        invader: invader.clone(),
                    }),
                ),
                EntrantKind::Learner {
                    learner,
                    iterations,
                    opponent,
                } => {
                    let (d, i) = (
                        named(&e.name, Role::Defender),
                        named(&e.name, Role::Invader),
                    );
                    match (self.policy(&d), self.policy(&i)) {
                        // Trained before a restart: the policies are stored already.
                        (Ok(d), Ok(i)) => (
                            Plan::Fixed([d.policy.table.clone(), i.policy.table.clone()]),
                            Some(PerRole {
                                defender: d.view.id.clone(),
                                invader: i.view.id.clone(),
                            }),
                        ),
                        _ => {
                            let opponent = match opponent {
                                None => None,
                                Some(o) => Some(tables([&o.defender, &o.invader])?),
                            };
                            let plan = Plan::Learner {
                                learner: learner.clone(),
                                iterations: *iterations,
                                opponent,
                            };
                            (plan, None)
                        }
                    }
                }
            };
            plans.push(plan);
            ids.push(known);
        }
        let learns = plans.iter().any(|p| matches!(p, Plan::Learner { .. }));
        // Training shares the training jobs' workers.
        let _permit = if learns {
            let mut cancel = live.cancel.subscribe();
            tokio::select! {
                permit = self.inner.trainings.permit() => Some(permit),
                _ = cancel.wait_for(|c| *c) => return Ok(None),
            }
        } else {
            None
        };
        let (game, seed, cancel) = (live.game.clone(), live.spec.seed, live.cancel.subscribe());
        let app = self.clone();
        let prepared = tokio::task::spawn_blocking(move || {
            // A cancel, or a server stop: a learner entrant's training ends within a chunk.
            let stop = || *cancel.borrow() || app.is_stopping();
            let prepared = prepare(&game, &nash, &plans, seed, &stop);
            let threshold = nash_threshold(&game, &nash);
            prepared.map(|p| (p, threshold))
        })
        .await
        .map_err(|e| AppError::internal(format!("preparation panicked: {e}")))?;
        let (entrants, nash_distance) = match prepared {
            Ok(p) => p,
            Err(PrepareError::Cancelled) if !live.cancelled() => {
                // Not cancelled: the server stops, and the tournament resumes at its next
                // start.
                return Err(AppError::new(
                    ErrorKind::Unavailable,
                    ErrorCode::ShuttingDown,
                    "the server is stopping",
                ));
            }
            Err(PrepareError::Cancelled) => return Ok(None),
            Err(PrepareError::Learner(k, m)) => {
                return Err(AppError::invalid(
                    ErrorCode::InvalidLearner,
                    format!("entrant {:?}: {m}", live.spec.entrants[k].name),
                ));
            }
        };
        let mut exploitability = Vec::with_capacity(entrants.len());
        for (k, p) in entrants.into_iter().enumerate() {
            if let Some([d, i]) = p.trained {
                let name = &live.spec.entrants[k].name;
                // Its unique name keeps one copy when a coordinator that lost its lease
                // trained the same entrant from the same seed.
                let d = self
                    .store_policy_once(named(name, Role::Defender), d)
                    .await?;
                let i = self
                    .store_policy_once(named(name, Role::Invader), i)
                    .await?;
                ids[k] = Some(PerRole {
                    defender: d,
                    invader: i,
                });
            }
            exploitability.push(PerRole {
                defender: p.exploitability.map(|e| e[0]),
                invader: p.exploitability.map(|e| e[1]),
            });
        }
        Ok(Some(Prepared {
            policies: ids,
            exploitability,
            nash_distance,
        }))
    }

    /// Plays every pairing not stored yet.
    async fn play(&self, live: &Arc<Live>) -> Result<TournamentStatus, AppError> {
        let (prepared, done) = {
            let st = live.lock();
            let done: HashSet<u32> = st.results.iter().map(|(p, _)| p.index).collect();
            (st.prepared.clone().expect("prepared"), done)
        };
        let mut schedule = Schedule::new(live.spec.remote(), &done);
        let mut tasks: JoinSet<Result<(), AppError>> = JoinSet::new();
        let mut running: HashMap<tokio::task::Id, Decision> = HashMap::new();
        let mut in_flight: HashMap<u32, String> = HashMap::new();
        let mut cancel = live.cancel.subscribe();
        let (started_tx, mut started_rx) = mpsc::unbounded_channel::<(u32, String)>();
        loop {
            if live.cancelled() {
                for id in in_flight.values() {
                    let _ = self.close_by_server(id).await;
                }
                tasks.abort_all();
                return Ok(TournamentStatus::Cancelled);
            }
            let (decisions, wake) = {
                let st = live.lock();
                let decisions = schedule.decide(&st.presence, Instant::now());
                (decisions, schedule.wake_at(&st.presence))
            };
            for d in decisions {
                let id = match &d {
                    Decision::Forfeit(p, role) => {
                        let result = PairingResult {
                            forfeited_by: Some(*role),
                            unplayed: live.spec.episodes,
                            ..PairingResult::default()
                        };
                        self.store_or_keep(live, vec![(*p, result)]).await;
                        continue;
                    }
                    Decision::Queue(pairings) => {
                        let batch = pairings
                            .iter()
                            .map(|&p| {
                                Ok((
                                    p,
                                    self.entrant_policy(&prepared, p.defender, Role::Defender)?,
                                    self.entrant_policy(&prepared, p.invader, Role::Invader)?,
                                ))
                            })
                            .collect::<Result<Vec<_>, AppError>>();
                        let (app, live) = (self.clone(), live.clone());
                        tasks
                            .spawn(async move { app.play_queued(&live, batch?).await })
                            .id()
                    }
                    Decision::Remote(p) => {
                        let seats = [
                            seat_of(&prepared, p.invader, Role::Invader),
                            seat_of(&prepared, p.defender, Role::Defender),
                        ];
                        let (app, live, started, p) =
                            (self.clone(), live.clone(), started_tx.clone(), *p);
                        tasks
                            .spawn(async move { app.play_remote(&live, p, seats, started).await })
                            .id()
                    }
                };
                running.insert(id, d);
            }
            if tasks.is_empty() && schedule.all_started() {
                return Ok(TournamentStatus::Finished);
            }
            let wake = wake.map(tokio::time::Instant::from_std);
            tokio::select! {
                joined = tasks.join_next_with_id(), if !tasks.is_empty() => {
                    let (id, outcome) = match joined {
                        Some(Ok((id, outcome))) => (id, outcome),
                        Some(Err(e)) => (e.id(), Err(AppError::internal(format!("pairing task failed: {e}")))),
                        None => continue,
                    };
                    let decision = running.remove(&id).expect("every task has its decision");
                    schedule.ended(&decision);
                    if let Decision::Remote(p) = &decision {
                        in_flight.remove(&p.index);
                    }
                    if let Err(e) = outcome {
                        if !self.is_ready() {
                            // A server stop: the tournament resumes at the next start.
                            return Err(e);
                        }
                        self.fail_pairings(live, &decision, &e).await;
                    }
                }
                Some((index, match_id)) = started_rx.recv() => {
                    in_flight.insert(index, match_id);
                }
                _ = cancel.changed() => {}
                _ = live.presence_changed.notified() => {}
                _ = tokio::time::sleep_until(wake.unwrap_or_else(tokio::time::Instant::now)), if wake.is_some() => {}
            }
        }
    }

    /// The policy entrant `k` plays in `role`.
    fn entrant_policy(
        &self,
        prepared: &Prepared,
        k: usize,
        role: Role,
    ) -> Result<Arc<StoredPolicy>, AppError> {
        let ids = prepared.policies[k]
            .as_ref()
            .ok_or_else(|| AppError::internal(format!("entrant {k} has no policies")))?;
        self.policy(match role {
            Role::Defender => &ids.defender,
            Role::Invader => &ids.invader,
        })
    }

    /// Stores the pairings of a decision whose task failed as failed pairings: they count
    /// for no one, and the tournament goes on.
    async fn fail_pairings(&self, live: &Arc<Live>, decision: &Decision, e: &AppError) {
        tracing::error!(tournament = %live.id, error = %e, "a pairing failed");
        let pairings = match decision {
            Decision::Queue(ps) => ps.clone(),
            Decision::Remote(p) | Decision::Forfeit(p, _) => vec![*p],
        };
        // A queued pairing a worker stored meanwhile keeps its result.
        let done: HashSet<u32> = live.lock().results.iter().map(|(p, _)| p.index).collect();
        let failed = pairings
            .into_iter()
            .filter(|p| !done.contains(&p.index))
            .map(|p| {
                let result = PairingResult {
                    error: Some(e.public_message()),
                    ..PairingResult::default()
                };
                (p, result)
            })
            .collect();
        self.store_or_keep(live, failed).await;
    }

    /// Stores results; if even that fails, keeps them in memory so that the tournament can
    /// finish (a restart would play those pairings again).
    async fn store_or_keep(&self, live: &Arc<Live>, results: Vec<(Pairing, PairingResult)>) {
        if let Err(e) = self.store_pairings(live, results.clone()).await {
            tracing::error!(tournament = %live.id, error = %e, "could not store pairings; kept in memory");
            live.lock().results.extend(results);
            live.publish(true);
        }
    }

    /// Stores pairings the coordinator ended (a remote entrant's match, a forfeit, a
    /// failure) and publishes them.
    async fn store_pairings(
        &self,
        live: &Arc<Live>,
        results: Vec<(Pairing, PairingResult)>,
    ) -> Result<(), AppError> {
        if live.lost.load(std::sync::atomic::Ordering::SeqCst) {
            // Another replica coordinates it now: its pairings are that one's to store.
            return Ok(());
        }
        let unix_ms = Now::read().unix_ms;
        let records: Vec<PairingRecord> = results
            .iter()
            .map(|(p, r)| PairingRecord {
                tournament_id: live.id.clone(),
                number: p.index,
                defender: live.spec.entrants[p.defender].name.clone(),
                invader: live.spec.entrants[p.invader].name.clone(),
                match_id: r.match_id.clone(),
                result: serde_json::to_string(r).expect("a result serialises"),
                created_at_ms: unix_ms,
            })
            .collect();
        self.inner.store.commit_pairings(&records, &[], &[]).await?;
        live.absorb(results);
        Ok(())
    }

    /// Plays a pairing with a remote entrant as a paced match and stores it.
    async fn play_remote(
        &self,
        live: &Arc<Live>,
        p: Pairing,
        seats: [SeatRequest; 2],
        started: mpsc::UnboundedSender<(u32, String)>,
    ) -> Result<(), AppError> {
        let [invader, defender] = seats;
        let created = self
            .create_match(
                CreateMatch {
                    game: GameInput::Spec(live.game.spec().clone()),
                    invader,
                    defender,
                    seed: Some(pairing_seed(live.spec.seed, p.index)),
                    // A rated match: its server seats draw from a secret key.
                    reproducible: false,
                    move_deadline_ms: Some(live.spec.move_deadline_ms),
                    paced: Some(Paced {
                        episodes: live.spec.episodes,
                    }),
                },
                &Caller::default(),
            )
            .await?;
        let _ = started.send((p.index, created.id.clone()));
        let event = live.pairing_event(&p, Some(created.id.clone()), None);
        let _ = live.events.send(TournamentEvent::MatchStarted(event));
        for (role, token) in &created.seats {
            let (me, other) = match role {
                Role::Defender => (p.defender, p.invader),
                Role::Invader => (p.invader, p.defender),
            };
            if let Some(a) = &live.assignments[me] {
                a.send_replace(Some(Assignment {
                    tournament_id: live.id.clone(),
                    match_id: created.id.clone(),
                    token: token.token.clone(),
                    role: *role,
                    opponent: live.spec.entrants[other].name.clone(),
                    episodes: live.spec.episodes,
                    move_deadline_ms: live.spec.move_deadline_ms,
                    pairing: p.index,
                }));
            }
        }
        let view = self.match_over(&created.id).await?;
        let now = Instant::now();
        for (k, role) in [(p.defender, Role::Defender), (p.invader, Role::Invader)] {
            if let Some(a) = &live.assignments[k] {
                // Playing a match to its end is being present; forfeiting it is not.
                if view.forfeited_by != Some(role) {
                    live.lock().presence.played(k, now);
                }
                a.send_if_modified(|a| {
                    if a.as_ref().is_some_and(|a| a.match_id == created.id) {
                        *a = None;
                        true
                    } else {
                        false
                    }
                });
            }
        }
        if view.status == MatchStatus::Interrupted || !self.is_ready() {
            return Err(AppError::new(
                ErrorKind::Unavailable,
                ErrorCode::Interrupted,
                "the server is stopping",
            ));
        }
        let mut result = PairingResult::default();
        for e in self.inner.store.list_episodes(&created.id).await? {
            let played = e
                .outcome
                .parse::<EpisodeOutcome>()
                .ok()
                .and_then(EpisodeOutcome::played);
            if let Some(kind) = played {
                result.add(kind, e.distance);
            }
        }
        result.defender_timeouts = view.seats.get(&Role::Defender).map_or(0, |s| s.timeouts);
        result.invader_timeouts = view.seats.get(&Role::Invader).map_or(0, |s| s.timeouts);
        match view.status {
            MatchStatus::Forfeited => {
                result.forfeited_by = view.forfeited_by;
                result.unplayed = live.spec.episodes.saturating_sub(result.episodes);
            }
            MatchStatus::Finished => {}
            other => {
                return Err(AppError::precondition(
                    ErrorCode::MatchOver,
                    format!(
                        "the pairing's match ended {other} after {} of {} episodes",
                        result.episodes, live.spec.episodes
                    ),
                ));
            }
        }
        result.match_id = Some(created.id.clone());
        self.store_pairings(live, vec![(p, result)]).await
    }
}

/// The seat entrant `k` takes in `role`: remote, or its policy.
fn seat_of(prepared: &Prepared, k: usize, role: Role) -> SeatRequest {
    match &prepared.policies[k] {
        None => SeatRequest::Remote,
        Some(ids) => SeatRequest::Policy(match role {
            Role::Defender => ids.defender.clone(),
            Role::Invader => ids.invader.clone(),
        }),
    }
}
