//! The open matches of this server and the writer that commits their episodes in groups:
//! one lock per match ([`Entry`]), a registry whose own lock is never held while a match
//! is locked, and one task that turns whatever commits wait into one transaction.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};

use tokio::sync::{mpsc, oneshot, watch};

use super::batch::Batch;
use super::state::MatchState;
use crate::app::Now;
use crate::app::error::{AppError, ErrorCode, ErrorKind};
use crate::app::limits::Permit;
use crate::app::states::MatchStatus;
use crate::store::{EpisodeRecord, MatchRecord, Store};

/// One match's lock and its move channel.
pub(super) struct Entry {
    pub(super) state: Mutex<MatchState>,
    pub(super) committed: watch::Sender<u64>,
    /// The creator's share of the open-match limit, released when the match ends (taken
    /// out by [`Entry::release`]; a batch keeps its ended matches' entries).
    pub(super) permit: Mutex<Option<Permit>>,
}

impl Entry {
    pub(super) fn lock(&self) -> std::sync::MutexGuard<'_, MatchState> {
        self.state.lock().expect("a match lock is never poisoned")
    }

    /// Gives the creator's share of the open-match limit back (the match has ended).
    pub(super) fn release(&self) {
        self.permit
            .lock()
            .expect("a permit lock is never poisoned")
            .take();
    }

    /// Tells waiting seats and watchers that move `seq` is committed.
    pub(super) fn notify(&self, seq: u64) {
        self.committed.send_if_modified(|v| {
            if seq > *v {
                *v = seq;
                true
            } else {
                false
            }
        });
    }
}

/// Work for the episode writer: records to commit in one transaction, then a reply.
struct Commit {
    matches: Vec<MatchRecord>,
    episodes: Vec<EpisodeRecord>,
    done: oneshot::Sender<Result<(), AppError>>,
}

/// The open matches and the writer that commits their episodes in groups.
pub(crate) struct Matches {
    map: RwLock<HashMap<String, Arc<Entry>>>,
    /// Open batches by id (their matches are in `map` too).
    batches: RwLock<HashMap<String, Arc<Batch>>>,
    writer: mpsc::Sender<Commit>,
    /// This server's replica id, written as the owner of every match record it writes.
    replica: String,
}

impl Matches {
    pub(crate) fn new(store: Arc<dyn Store>, replica: String) -> Matches {
        let (tx, rx) = mpsc::channel(4096);
        tokio::spawn(write_loop(store, rx, replica.clone()));
        Matches {
            map: RwLock::new(HashMap::new()),
            batches: RwLock::new(HashMap::new()),
            writer: tx,
            replica,
        }
    }

    /// `rec` as this replica's: the one that holds the match in memory.
    pub(crate) fn owned(&self, mut rec: MatchRecord) -> MatchRecord {
        rec.owner = Some(self.replica.clone());
        rec
    }

    pub(crate) fn len(&self) -> usize {
        self.map.read().expect("lock").len()
    }

    /// Whether match `id` is open (in memory).
    pub(crate) fn contains(&self, id: &str) -> bool {
        self.get(id).is_some()
    }

    pub(super) fn get(&self, id: &str) -> Option<Arc<Entry>> {
        self.map.read().expect("lock").get(id).cloned()
    }

    pub(super) fn insert(&self, id: String, entry: Arc<Entry>) {
        self.map.write().expect("lock").insert(id, entry);
    }

    pub(super) fn remove(&self, id: &str) {
        self.map.write().expect("lock").remove(id);
    }

    /// Every open match (the registry's lock is released before any match is locked).
    pub(super) fn entries(&self) -> Vec<Arc<Entry>> {
        self.map.read().expect("lock").values().cloned().collect()
    }

    pub(super) fn get_batch(&self, id: &str) -> Option<Arc<Batch>> {
        self.batches.read().expect("lock").get(id).cloned()
    }

    pub(super) fn insert_batch(&self, id: String, batch: Arc<Batch>) {
        self.batches.write().expect("lock").insert(id, batch);
    }

    pub(super) fn remove_batch(&self, id: &str) {
        self.batches.write().expect("lock").remove(id);
    }

    /// Every open batch.
    pub(super) fn batches(&self) -> Vec<Arc<Batch>> {
        self.batches
            .read()
            .expect("lock")
            .values()
            .cloned()
            .collect()
    }

    /// Commits records in one transaction (grouped with whatever else is waiting).
    pub(super) async fn commit(
        &self,
        matches: Vec<MatchRecord>,
        episodes: Vec<EpisodeRecord>,
    ) -> Result<(), AppError> {
        let wait = self.commit_later(matches, episodes).await?;
        wait.await
            .map_err(|_| AppError::internal("the episode writer stopped"))?
    }

    /// Hands records to the writer; the receiver tells when they are committed.
    pub(super) async fn commit_later(
        &self,
        matches: Vec<MatchRecord>,
        episodes: Vec<EpisodeRecord>,
    ) -> Result<oneshot::Receiver<Result<(), AppError>>, AppError> {
        let (done, wait) = oneshot::channel();
        self.writer
            .send(Commit {
                matches,
                episodes,
                done,
            })
            .await
            .map_err(|_| {
                AppError::new(
                    ErrorKind::Unavailable,
                    ErrorCode::ShuttingDown,
                    "the server is stopping",
                )
            })?;
        Ok(wait)
    }

    /// Marks every open match interrupted (shutdown).
    pub(crate) async fn interrupt_all(&self) -> usize {
        let entries: Vec<Arc<Entry>> = self
            .map
            .write()
            .expect("lock")
            .drain()
            .map(|(_, e)| e)
            .collect();
        let unix_ms = Now::read().unix_ms;
        let mut records = Vec::new();
        let mut episodes = Vec::new();
        for e in &entries {
            let (_, rec, ep) = e.lock().end(MatchStatus::Interrupted, None, unix_ms);
            records.push(rec);
            episodes.extend(ep);
            e.release();
        }
        let n = records.len();
        if let Err(e) = self.commit(records, episodes).await {
            tracing::error!(error = %e, "could not record interrupted matches");
        }
        n
    }
}

/// Commits what arrives, grouping everything waiting into one transaction.
async fn write_loop(store: Arc<dyn Store>, mut rx: mpsc::Receiver<Commit>, replica: String) {
    while let Some(first) = rx.recv().await {
        let mut batch = vec![first];
        while batch.len() < 512 {
            match rx.try_recv() {
                Ok(c) => batch.push(c),
                Err(_) => break,
            }
        }
        let matches: Vec<MatchRecord> = batch
            .iter()
            .flat_map(|c| c.matches.iter().cloned())
            .map(|mut m| {
                m.owner = Some(replica.clone());
                m
            })
            .collect();
        let episodes: Vec<EpisodeRecord> = batch
            .iter()
            .flat_map(|c| c.episodes.iter().cloned())
            .collect();
        let result = store
            .commit(&matches, &episodes)
            .await
            .map_err(AppError::from);
        if let Err(e) = &result {
            tracing::error!(error = %e, "episode commit failed");
        }
        for c in batch {
            let _ = c.done.send(result.clone());
        }
    }
}
