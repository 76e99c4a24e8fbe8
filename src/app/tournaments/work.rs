//! In-process pairings as work items: the coordinator of a tournament queues every pairing
//! of two server-side entrants in the store ([`crate::store::PairingWorkRecord`]), and any
//! replica with a free pairing worker claims one (a lease it renews with its others),
//! plays it on its blocking pool, and stores it with its match and episodes in the
//! transaction that deletes the queued row. That delete is fenced by the worker's lease
//! and the pairing's primary key stores its result once, so a worker that paused past its
//! lease, or played a pairing another replica finished first, writes nothing.
//!
//! The coordinator learns of stored pairings from the store's tournament changes (on
//! PostgreSQL `LISTEN/NOTIFY`, on a SQLite file its own writes), and reads them back; a
//! pairing played here is handed to it at once. The worker's result depends only on the
//! tournament's seed and the pairing's number ([`pairing_seed`]), not on which replica
//! plays it: the standings are those of one process, and of `territory tournament`.

use std::collections::HashSet;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{OwnedSemaphorePermit, broadcast};

use super::stored::{Stored, read_pairings};
use super::{Live, TournamentEvent};
use crate::app::error::AppError;
use crate::app::matches::played_match_records;
use crate::app::{App, Now, StoredPolicy, now_ms, random_hex};
use crate::game::{Game, GameSpec};
use crate::store::{LeaseKind, PairingRecord, PairingWorkRecord, StoreError, Work};
use crate::tournament::{Pairing, PairingResult, pairing_seed, play_pairing};

/// How often a coordinator waiting for queued pairings reads the store when it heard
/// nothing (a notification lost with a connection).
const POLL_STORED: Duration = Duration::from_secs(1);

impl App {
    /// Queues `pairings` for any replica to play and waits until every one is stored
    /// (played, or failed) and counted in `live`; returns early when the tournament is
    /// cancelled or lost.
    pub(super) async fn play_queued(
        &self,
        live: &Arc<Live>,
        pairings: Vec<(Pairing, Arc<StoredPolicy>, Arc<StoredPolicy>)>,
    ) -> Result<(), AppError> {
        let store = &self.inner.store;
        let now = now_ms();
        let wanted: HashSet<u32> = pairings.iter().map(|(p, ..)| p.index).collect();
        let work: Vec<PairingWorkRecord> = pairings
            .iter()
            .map(|(p, d, i)| PairingWorkRecord {
                id: PairingWorkRecord::id_of(&live.id, p.index),
                tournament_id: live.id.clone(),
                number: p.index,
                defender: p.defender as u32,
                invader: p.invader as u32,
                defender_policy: d.view.id.clone(),
                invader_policy: i.view.id.clone(),
                created_at_ms: now,
            })
            .collect();
        // Listening before queueing: no pairing is stored unheard.
        let mut changes = store.tournament_changes();
        // A failure to queue is the database's, not the pairings': try again (a stop ends
        // the wait; the tournament resumes at the next start).
        while let Err(e) = store.queue_pairings(&work).await {
            if live.cancelled() {
                return Ok(());
            }
            if !self.is_ready() {
                return Err(e.into());
            }
            tracing::warn!(tournament = %live.id, error = %e, "could not queue pairings; trying again");
            tokio::time::sleep(POLL_STORED).await;
        }
        if let Err(e) = self.claim_pairings().await {
            tracing::warn!(tournament = %live.id, error = %e, "could not claim queued pairings");
        }
        let mut listening = true;
        loop {
            let missing = {
                let st = live.lock();
                let done: HashSet<u32> = st.results.iter().map(|(p, _)| p.index).collect();
                wanted.difference(&done).count()
            };
            if missing == 0 || live.cancelled() {
                return Ok(());
            }
            let mut heard = false;
            tokio::select! {
                _ = live.results_changed.notified() => {}
                r = changes.recv(), if listening => {
                    heard = match r {
                        Ok(id) => id == live.id,
                        // Something may have been missed.
                        Err(broadcast::error::RecvError::Lagged(_)) => true,
                        // The store is closing: the poll goes on alone.
                        Err(broadcast::error::RecvError::Closed) => {
                            listening = false;
                            true
                        }
                    };
                    // Many pairings stored at once are read back once.
                    while let Ok(id) = changes.try_recv() {
                        heard |= id == live.id;
                    }
                }
                _ = tokio::time::sleep(POLL_STORED) => heard = true,
            }
            if heard && let Err(e) = self.absorb_stored(live).await {
                if !self.is_ready() {
                    return Err(e);
                }
                // A read that failed is read again at the next change or poll.
                tracing::warn!(tournament = %live.id, error = %e, "could not read stored pairings; trying again");
            }
        }
    }

    /// Counts in `live` the pairings stored (by any replica) that it has not counted yet.
    async fn absorb_stored(&self, live: &Arc<Live>) -> Result<(), AppError> {
        let records = self.inner.store.list_pairings(&live.id).await?;
        let known: HashSet<u32> = live.lock().results.iter().map(|(p, _)| p.index).collect();
        let fresh: Vec<PairingRecord> = records
            .into_iter()
            .filter(|r| !known.contains(&r.number))
            .collect();
        if fresh.is_empty() {
            return Ok(());
        }
        live.absorb(read_pairings(&live.id, &live.spec, &fresh)?);
        Ok(())
    }

    /// Claims queued pairings while a pairing worker is free here, and plays each on a task
    /// of its own.
    pub(crate) async fn claim_pairings(&self) -> Result<(), AppError> {
        let r = &self.inner.replica;
        while let Ok(permit) = self.inner.pairing_workers.clone().try_acquire_owned() {
            let now = now_ms();
            let Some(id) = self
                .inner
                .store
                .claim_work(Work::Pairing, &r.id, now, r.until(now))
                .await?
            else {
                break;
            };
            let app = self.clone();
            tokio::spawn(async move { app.run_claimed_pairing(id, permit).await });
        }
        Ok(())
    }

    /// Plays a claimed pairing, gives its lease back, and claims the next, under one
    /// worker's permit, until the queue is empty.
    async fn run_claimed_pairing(&self, mut id: String, permit: OwnedSemaphorePermit) {
        let r = &self.inner.replica;
        loop {
            match self.play_claimed_pairing(&id).await {
                Ok(()) => self.release_lease(LeaseKind::Pairing, &id).await,
                Err(e) if !self.is_ready() => {
                    tracing::info!(pairing = %id, error = %e, "pairing stopped by shutdown; another replica or the next start plays it");
                    break;
                }
                Err(e) => {
                    // Its lease is kept until it expires: the pairing is tried again then
                    // (here or elsewhere), not at once in a loop.
                    tracing::warn!(pairing = %id, error = %e, "a queued pairing could not be played; it is claimed again when its lease expires");
                    break;
                }
            }
            if !self.is_ready() {
                break;
            }
            let now = now_ms();
            match self
                .inner
                .store
                .claim_work(Work::Pairing, &r.id, now, r.until(now))
                .await
            {
                Ok(Some(next)) => id = next,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = %e, "could not claim queued pairings");
                    break;
                }
            }
        }
        drop(permit);
    }

    /// Plays one queued pairing and stores it (unless another replica did, or the
    /// tournament ended meanwhile).
    async fn play_claimed_pairing(&self, id: &str) -> Result<(), AppError> {
        let store = &self.inner.store;
        let work = match store.pairing_work(id).await {
            Ok(w) => w,
            // Stored or withdrawn since the claim.
            Err(StoreError::NotFound(_)) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        let live = self.inner.tournaments.get(&work.tournament_id);
        let (spec, game) = match &live {
            Some(l) => (l.spec.clone(), l.game.clone()),
            None => {
                let rec = store.get_tournament(&work.tournament_id).await?;
                let stored = Stored::read(&rec, &[])?;
                if stored.status.is_final() {
                    store.withdraw_pairing_work(&work.tournament_id).await?;
                    return Ok(());
                }
                let game = GameSpec::from_json(&stored.spec.game.to_string()).map_err(|e| {
                    AppError::internal(format!(
                        "tournament {}: stored game unreadable: {e}",
                        work.tournament_id
                    ))
                })?;
                (stored.spec, Arc::new(Game::new(game)))
            }
        };
        let pairing = Pairing {
            index: work.number,
            defender: work.defender as usize,
            invader: work.invader as usize,
        };
        let entrant = |k: usize| {
            spec.entrants.get(k).map(|e| e.name.clone()).ok_or_else(|| {
                AppError::internal(format!(
                    "queued pairing {id}: tournament {} has no entrant {k}",
                    work.tournament_id
                ))
            })
        };
        let (defender, invader) = (entrant(pairing.defender)?, entrant(pairing.invader)?);
        let seed = pairing_seed(spec.seed, pairing.index);
        let played = match (
            self.policy_anywhere(&work.defender_policy).await?,
            self.policy_anywhere(&work.invader_policy).await?,
        ) {
            (Ok(d), Ok(i)) => {
                let (game, episodes, match_id) =
                    (game.clone(), spec.episodes, format!("m_{}", random_hex(8)));
                tokio::task::spawn_blocking(move || {
                    let mut logs = Vec::with_capacity(episodes as usize);
                    let mut r = play_pairing(
                        &game,
                        &d.policy.table,
                        &i.policy.table,
                        episodes,
                        seed,
                        Some(&mut |l| logs.push(l)),
                    );
                    let (m, e) = played_match_records(
                        &match_id,
                        &game,
                        seed,
                        [&i, &d],
                        &r,
                        &logs,
                        Now::read().unix_ms,
                    );
                    r.match_id = Some(match_id);
                    (r, vec![m], e)
                })
                .await
                .map_err(|e| AppError::internal(format!("pairing play panicked: {e}")))
            }
            (Err(e), _) | (_, Err(e)) => Err(e),
        };
        // A pairing that cannot be played is stored as failed: it counts for no one.
        let (result, matches, episodes) = played.unwrap_or_else(|e| {
            tracing::error!(pairing = %id, error = %e, "a pairing failed");
            let r = PairingResult {
                error: Some(e.public_message()),
                ..PairingResult::default()
            };
            (r, Vec::new(), Vec::new())
        });
        let record = PairingRecord {
            tournament_id: work.tournament_id.clone(),
            number: pairing.index,
            defender,
            invader,
            match_id: result.match_id.clone(),
            result: serde_json::to_string(&result).expect("a result serialises"),
            created_at_ms: Now::read().unix_ms,
        };
        let me = &self.inner.replica.id;
        match store
            .commit_pairing_work(id, me, &record, &matches, &episodes)
            .await
        {
            Ok(true) => {
                tracing::info!(tournament = %work.tournament_id, pairing = pairing.index, replica = %me, "played a queued pairing");
                if let Some(live) = live {
                    live.absorb(vec![(pairing, result)]);
                }
            }
            Ok(false) => {
                tracing::warn!(pairing = %id, "a queued pairing was stored, withdrawn or taken by another replica while played here; this play is not stored");
            }
            Err(e) => return Err(e.into()),
        }
        Ok(())
    }

    /// A policy by id, loading the policies other replicas stored when this one lacks it:
    /// the outer error is the database's (the pairing is tried again later), the inner one
    /// says that no replica stored such a policy.
    async fn policy_anywhere(
        &self,
        id: &str,
    ) -> Result<Result<Arc<StoredPolicy>, AppError>, AppError> {
        if let Ok(p) = self.policy(id) {
            return Ok(Ok(p));
        }
        self.refresh_policies().await?;
        Ok(self.policy(id))
    }
}

impl Live {
    /// Counts pairings stored by a worker (any not counted yet), tells the watchers, and
    /// wakes the coordinator.
    pub(super) fn absorb(&self, results: Vec<(Pairing, PairingResult)>) {
        let (fresh, last) = {
            let mut st = self.lock();
            let known: HashSet<u32> = st.results.iter().map(|(p, _)| p.index).collect();
            let fresh: Vec<(Pairing, PairingResult)> = results
                .into_iter()
                .filter(|(p, _)| !known.contains(&p.index))
                .collect();
            st.results.extend(fresh.iter().cloned());
            (fresh, st.results.len() == self.spec.pairings())
        };
        if fresh.is_empty() {
            return;
        }
        for (p, r) in fresh {
            let event = self.pairing_event(&p, r.match_id.clone(), Some(r));
            let _ = self.events.send(TournamentEvent::MatchFinished(event));
        }
        self.publish(last);
        self.results_changed.notify_one();
    }
}
