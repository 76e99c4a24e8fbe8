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
use crate::states::MatchStatus;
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

/// Rows (match and episode records) of a small commit, and of each chunk of a large one.
/// A large commit (a batch's creation, its groups of episodes, its end) is written in
/// chunks of this many rows, each in a transaction of its own, and the small commits of
/// single moves that wait meanwhile go first: a move waits behind at most one chunk,
/// never behind the thousands of rows of a batch of 1024 matches.
const CHUNK_ROWS: usize = 256;

/// The open matches and the writer that commits their episodes in groups.
pub(crate) struct Matches {
    map: RwLock<HashMap<String, Arc<Entry>>>,
    /// Open batches by id (their matches are in `map` too).
    batches: RwLock<HashMap<String, Arc<Batch>>>,
    writer: mpsc::Sender<Commit>,
    /// The chunks of large commits, which the writer takes when no small one waits.
    bulk: mpsc::Sender<Commit>,
    /// This server's replica id, written as the owner of every match record it writes.
    replica: String,
}

impl Matches {
    pub(crate) fn new(store: Arc<dyn Store>, replica: String) -> Matches {
        let (tx, rx) = mpsc::channel(4096);
        let (bulk, bulk_rx) = mpsc::channel(64);
        tokio::spawn(write_loop(store, rx, bulk_rx, replica.clone()));
        Matches {
            map: RwLock::new(HashMap::new()),
            batches: RwLock::new(HashMap::new()),
            writer: tx,
            bulk,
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

    /// Commits records: in one transaction (grouped with whatever else is waiting) when
    /// they are at most [`CHUNK_ROWS`], else in chunks of that many.
    pub(super) async fn commit(
        &self,
        matches: Vec<MatchRecord>,
        episodes: Vec<EpisodeRecord>,
    ) -> Result<(), AppError> {
        let wait = self.commit_later(matches, episodes).await?;
        wait.await
            .map_err(|_| AppError::internal("the episode writer stopped"))?
    }

    /// Hands records to the writer; the receiver tells when they are committed (all of
    /// them, or the first failure).
    pub(super) async fn commit_later(
        &self,
        matches: Vec<MatchRecord>,
        episodes: Vec<EpisodeRecord>,
    ) -> Result<oneshot::Receiver<Result<(), AppError>>, AppError> {
        let stopping = |_| {
            AppError::new(
                ErrorKind::Unavailable,
                ErrorCode::ShuttingDown,
                "the server is stopping",
            )
        };
        let (done, wait) = oneshot::channel();
        if matches.len() + episodes.len() <= CHUNK_ROWS {
            self.writer
                .send(Commit {
                    matches,
                    episodes,
                    done,
                })
                .await
                .map_err(stopping)?;
            return Ok(wait);
        }
        let mut chunks = Vec::new();
        let mut matches = matches.into_iter().peekable();
        let mut episodes = episodes.into_iter().peekable();
        while matches.peek().is_some() || episodes.peek().is_some() {
            let m: Vec<MatchRecord> = matches.by_ref().take(CHUNK_ROWS).collect();
            let e: Vec<EpisodeRecord> = episodes.by_ref().take(CHUNK_ROWS - m.len()).collect();
            let (chunk_done, chunk_wait) = oneshot::channel();
            self.bulk
                .send(Commit {
                    matches: m,
                    episodes: e,
                    done: chunk_done,
                })
                .await
                .map_err(stopping)?;
            chunks.push(chunk_wait);
        }
        tokio::spawn(async move {
            let mut result = Ok(());
            for chunk in chunks {
                let stored = chunk
                    .await
                    .unwrap_or_else(|_| Err(AppError::internal("the episode writer stopped")));
                if result.is_ok() {
                    result = stored;
                }
            }
            let _ = done.send(result);
        });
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

/// Commits what arrives, grouping the small commits waiting into one transaction, with at
/// most one chunk of a large commit, taken only when no small commit waits first.
async fn write_loop(
    store: Arc<dyn Store>,
    mut rx: mpsc::Receiver<Commit>,
    mut bulk: mpsc::Receiver<Commit>,
    replica: String,
) {
    loop {
        let first = tokio::select! {
            biased;
            Some(c) = rx.recv() => c,
            Some(c) = bulk.recv() => c,
            else => break,
        };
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
