//! Training jobs: validated on submission, queued behind a bounded pool of workers, run on
//! the blocking pool, followed live through a `watch` channel, stored with their curve
//! (each test with its exact NashConv, from the start and over every start, when the game
//! is small enough to solve) and both trained policies.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, RwLock};

use tokio::sync::{Semaphore, watch};

use super::error::{AppError, ErrorCode, ErrorKind};
use super::limits::{Caller, Held};
use super::views::{CreatedTraining, TrainingView};
use super::{App, AppConfig, GameInput, game_name, now_ms, random_hex, tokens};
use crate::game::{Game, Role};
use crate::learn::{
    AnyLearner, LearnerSpec, TrainConfig, build_learner, train_until, trained_policy,
};
use crate::states::TrainingStatus;
use crate::store::TrainingRecord;

/// A request to train a defender and an invader against each other.
#[derive(Clone, Debug)]
pub struct TrainingRequest {
    /// The game.
    pub game: GameInput,
    /// The defender's learner.
    pub defender: LearnerSpec,
    /// The invader's learner.
    pub invader: LearnerSpec,
    /// Iterations.
    pub iterations: u64,
    /// Seed (drawn when absent).
    pub seed: Option<u64>,
    /// Test every this many iterations (default: a tenth of the run).
    pub eval_every: Option<u64>,
    /// Episodes per test (default 200).
    pub eval_episodes: Option<u32>,
}

/// How often a running training's progress is written to the store.
const PROGRESS_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

pub(crate) struct Trainings {
    jobs: RwLock<HashMap<String, watch::Sender<TrainingView>>>,
    workers: Arc<Semaphore>,
    active: Arc<AtomicUsize>,
    capacity: usize,
    /// Woken when a job run here ends (its submitter's share of the limits comes back).
    ended: tokio::sync::Notify,
}

impl Trainings {
    pub(crate) fn new(config: &AppConfig) -> Trainings {
        Trainings {
            jobs: RwLock::new(HashMap::new()),
            workers: Arc::new(Semaphore::new(config.training_workers.max(1))),
            active: Arc::new(AtomicUsize::new(0)),
            capacity: config.training_workers.max(1) + config.training_queue,
            ended: tokio::sync::Notify::new(),
        }
    }

    /// The job of training `id` when it runs here (its progress channel).
    fn job(&self, id: &str) -> Option<watch::Sender<TrainingView>> {
        self.jobs.read().expect("lock").get(id).cloned()
    }

    /// A worker slot (tournaments train their learner entrants on the same workers).
    pub(crate) async fn permit(&self) -> Option<tokio::sync::OwnedSemaphorePermit> {
        self.workers.clone().acquire_owned().await.ok()
    }

    /// A worker slot, when one is free now.
    pub(crate) fn try_permit(&self) -> Option<tokio::sync::OwnedSemaphorePermit> {
        self.workers.clone().try_acquire_owned().ok()
    }

    pub(crate) fn active(&self) -> usize {
        self.active.load(Ordering::SeqCst)
    }
}

fn record(v: &TrainingView, request: &str) -> TrainingRecord {
    TrainingRecord {
        id: v.id.clone(),
        status: v.status.name().into(),
        request: request.to_string(),
        done: v.done,
        total: v.iterations,
        curve: Some(serde_json::to_string(&v.curve).expect("curve serialises")),
        defender_policy: v.defender_policy.clone(),
        invader_policy: v.invader_policy.clone(),
        error: v.error.clone(),
        created_at_ms: v.created_at_ms,
        updated_at_ms: v.updated_at_ms,
    }
}

impl App {
    /// Validates and queues a training job.
    pub async fn start_training(
        &self,
        req: TrainingRequest,
        admin: Option<&str>,
        caller: &Caller,
    ) -> Result<CreatedTraining, AppError> {
        self.check_admin(admin)?;
        let spec = req.game.resolve()?;
        let game = Game::new(spec.clone());
        let cfg = &self.inner.config;
        if game.num_states() > cfg.max_policy_states {
            return Err(AppError::new(
                ErrorKind::TooLarge,
                ErrorCode::GameTooLarge,
                format!(
                    "the grid has {} positions; trainings take at most {}",
                    game.num_states(),
                    cfg.max_policy_states
                ),
            ));
        }
        if req.iterations == 0 || req.iterations > cfg.max_training_iterations {
            return Err(AppError::invalid(
                ErrorCode::InvalidIterations,
                format!(
                    "iterations must be between 1 and {}, got {}",
                    cfg.max_training_iterations, req.iterations
                ),
            ));
        }
        let eval_every = req
            .eval_every
            .unwrap_or(super::defaults::eval_every(req.iterations));
        let eval_episodes = req.eval_episodes.unwrap_or(super::defaults::EVAL_EPISODES);
        if eval_episodes == 0 || eval_episodes > 100_000 {
            return Err(AppError::invalid(
                ErrorCode::InvalidEvalEpisodes,
                format!("eval_episodes must be between 1 and 100000, got {eval_episodes}"),
            ));
        }
        if eval_every == 0 {
            return Err(AppError::invalid(
                ErrorCode::InvalidEvalEvery,
                "eval_every must be at least 1",
            ));
        }
        if req.iterations / eval_every > 10_000 {
            return Err(AppError::unprocessable(
                ErrorCode::InvalidEvalEvery,
                "eval_every must leave at most 10000 tests per run (iterations / eval_every)",
            ));
        }
        let nash = if [&req.defender, &req.invader]
            .iter()
            .any(|s| s.algorithm == crate::learn::Algorithm::Nash)
        {
            Some(self.nash_for(&spec, caller).await?)
        } else {
            None
        };
        // Build both players now so that bad parameters are refused before queueing (the
        // runner builds them again from the stored request).
        build_learner(&game, Role::Defender, &req.defender, nash.as_deref()).map_err(|e| {
            AppError::unprocessable(ErrorCode::InvalidLearner, format!("defender: {e}"))
        })?;
        build_learner(&game, Role::Invader, &req.invader, nash.as_deref()).map_err(|e| {
            AppError::unprocessable(ErrorCode::InvalidLearner, format!("invader: {e}"))
        })?;
        let held = self.inner.limiter.acquire(
            Held::Training,
            caller,
            cfg.limits.trainings_per_address,
            None,
        )?;
        let t = &self.inner.trainings;
        if t.active.fetch_add(1, Ordering::SeqCst) >= t.capacity {
            t.active.fetch_sub(1, Ordering::SeqCst);
            return Err(AppError::exhausted(
                ErrorCode::TrainingQueueFull,
                format!(
                    "{} training jobs are queued or running, the limit of this server; retry later",
                    t.capacity
                ),
                std::time::Duration::from_secs(5),
            ));
        }
        let now = now_ms();
        let id = format!("t_{}", random_hex(8));
        let seed = req.seed.unwrap_or_else(super::random_seed);
        let (owner_token, owner_hash) = tokens::issue();
        let view = TrainingView {
            id: id.clone(),
            status: TrainingStatus::Queued,
            game: game_name(&spec),
            defender: req.defender.clone(),
            invader: req.invader.clone(),
            iterations: req.iterations,
            seed,
            done: 0,
            curve: Vec::new(),
            defender_policy: None,
            invader_policy: None,
            error: None,
            created_at_ms: now,
            updated_at_ms: now,
        };
        let request = serde_json::json!({
            "game": spec.to_json(), "defender": req.defender, "invader": req.invader,
            "iterations": req.iterations, "seed": seed, "eval_every": eval_every, "eval_episodes": eval_episodes,
            "owner_token_hash": hex::encode(owner_hash),
        })
        .to_string();
        // A worker free here runs it at once (its lease taken before it is stored, so that
        // no other replica claims it meanwhile); otherwise it waits in the store as queued
        // work for the first replica with a free worker.
        let here = match t.try_permit() {
            Some(permit) => match self
                .take_lease(crate::store::LeaseKind::Training, &id)
                .await
            {
                Ok(true) => Some(permit),
                _ => None,
            },
            None => None,
        };
        let stored = async {
            self.inner
                .store
                .insert_tokens(&[tokens::record(&owner_hash, &id, now)])
                .await?;
            self.inner
                .store
                .upsert_training(&record(&view, &request))
                .await
        };
        if let Err(e) = stored.await {
            t.active.fetch_sub(1, Ordering::SeqCst);
            if here.is_some() {
                self.release_lease(crate::store::LeaseKind::Training, &id)
                    .await;
            }
            return Err(e.into());
        }
        match here {
            Some(permit) => self.run_training(id.clone(), permit),
            None => self.inner.replica.wake.notify_one(),
        }
        let app = self.clone();
        tokio::spawn(async move {
            // This server's share of the limits lasts until the job ends, wherever it runs.
            let _held = held;
            app.until_training_ends(&id).await;
            app.inner.trainings.active.fetch_sub(1, Ordering::SeqCst);
        });
        Ok(CreatedTraining {
            training: view,
            owner_token,
        })
    }

    /// Cancels a queued or running training for its owner (the owner token its creation
    /// returned) or the operator (the admin token). Answers at once: a job running here is
    /// `cancelling` until its worker stops (within a second; it stores no policy), then
    /// `cancelled`; a queued one is `cancelled` at once; one running on another replica is
    /// answered with that replica's address; one already over is returned as it is.
    pub async fn cancel_training(
        &self,
        id: &str,
        admin: Option<&str>,
        owner: Option<&str>,
    ) -> Result<TrainingView, AppError> {
        let rec = self
            .inner
            .store
            .get_training(id)
            .await
            .map_err(|e| match e {
                crate::store::StoreError::NotFound(_) => training_not_found(id),
                e => e.into(),
            })?;
        let request: serde_json::Value = serde_json::from_str(&rec.request)
            .map_err(|e| AppError::internal(format!("stored training {id}: {e}")))?;
        self.check_owner(
            request["owner_token_hash"].as_str(),
            admin,
            owner,
            &format!("training {id:?}"),
        )
        .await?;
        let local = self.inner.trainings.job(id);
        if let Some(tx) = local {
            tx.send_modify(|v| {
                if !v.status.is_final() {
                    v.status = TrainingStatus::Cancelling;
                    v.updated_at_ms = now_ms();
                }
            });
            return Ok(tx.borrow().clone());
        }
        let mut view = view_of_record(&rec)?;
        if view.status.is_final() {
            return Ok(view);
        }
        let kind = crate::store::LeaseKind::Training;
        if let Some(holder) = self.holder(kind, id).await? {
            return Err(AppError::elsewhere(&format!("training {id:?}"), holder));
        }
        // Queued, or left by a replica that died: cancelled here, under its lease so that
        // no replica claims it meanwhile.
        if !self.take_lease(kind, id).await? {
            return Err(AppError {
                retry_after: Some(std::time::Duration::from_secs(1)),
                ..AppError::new(
                    ErrorKind::Unavailable,
                    ErrorCode::NotReady,
                    format!("training {id:?} is being claimed this moment: retry"),
                )
            });
        }
        view.status = TrainingStatus::Cancelled;
        view.updated_at_ms = now_ms();
        let written = self
            .inner
            .store
            .upsert_training_leased(&record(&view, &rec.request), &self.inner.replica.id)
            .await;
        self.release_lease(kind, id).await;
        written?;
        self.inner.trainings.ended.notify_waiters();
        Ok(view)
    }

    /// Returns once the training `id` is no longer queued or running.
    async fn until_training_ends(&self, id: &str) {
        loop {
            // Armed before the look, so that a job ending meanwhile still wakes it.
            let ended = self.inner.trainings.ended.notified();
            tokio::pin!(ended);
            ended.as_mut().enable();
            let rx = self.inner.trainings.job(id).map(|tx| tx.subscribe());
            if let Some(mut rx) = rx {
                let _ = rx.wait_for(|v| v.status.is_final()).await;
                return;
            }
            match self.inner.store.get_training(id).await {
                Ok(rec)
                    if rec
                        .status
                        .parse::<TrainingStatus>()
                        .map_or(true, |s| s.is_final()) =>
                {
                    return;
                }
                Err(crate::store::StoreError::NotFound(_)) => return,
                _ => {}
            }
            // A job ending here, or (run by another replica) the next look at the store.
            tokio::select! {
                _ = ended => {}
                _ = tokio::time::sleep(std::time::Duration::from_millis(250)) => {}
            }
        }
    }

    /// The training jobs running here now.
    pub(crate) fn training_job_ids(&self) -> std::collections::HashSet<String> {
        self.inner
            .trainings
            .jobs
            .read()
            .expect("lock")
            .keys()
            .cloned()
            .collect()
    }

    /// This replica's training jobs whose lease another replica has taken: they run on to
    /// their end here, but write nothing more.
    pub(crate) fn mark_lost_trainings(&self, holds: impl Fn(&str) -> bool) {
        let jobs = self.inner.trainings.jobs.read().expect("lock");
        for (id, tx) in jobs.iter() {
            if !holds(id) && !tx.borrow().status.is_final() {
                tracing::warn!(training = %id, "lost the lease of a training to another replica");
            }
        }
    }

    /// Runs the stored training `id` (claimed by this replica) on a worker slot, from its
    /// stored request: its seed, so that a training run again after its runner died gives
    /// the result an uninterrupted run gives. Progress and the result are written only
    /// while this replica holds the training's lease.
    pub(crate) fn run_training(&self, id: String, permit: tokio::sync::OwnedSemaphorePermit) {
        let app = self.clone();
        tokio::spawn(async move {
            if let Err(e) = app.run_claimed(&id, permit).await {
                tracing::error!(training = %id, error = %e, "training failed");
            }
            app.inner.trainings.jobs.write().expect("lock").remove(&id);
            app.inner.trainings.ended.notify_waiters();
            app.release_lease(crate::store::LeaseKind::Training, &id)
                .await;
            // A worker is free: claim the next queued training now, not at the next round.
            if app.is_ready()
                && let Err(e) = app.claim_trainings().await
            {
                tracing::warn!(error = %e, "could not claim the next training");
            }
        });
    }

    async fn run_claimed(
        &self,
        id: &str,
        permit: tokio::sync::OwnedSemaphorePermit,
    ) -> Result<(), AppError> {
        let me = self.inner.replica.id.clone();
        let rec = self.inner.store.get_training(id).await?;
        let request = rec.request.clone();
        let mut view = view_of_record(&rec)?;
        if view.status == TrainingStatus::Cancelling {
            // Cancelled while its runner stopped.
            view.status = TrainingStatus::Cancelled;
            view.updated_at_ms = now_ms();
            self.inner
                .store
                .upsert_training_leased(&record(&view, &request), &me)
                .await?;
            return Ok(());
        }
        let planned = self.plan(&rec).await;
        let (game, defender, invader, config) = match planned {
            Ok(p) => p,
            Err(e) => {
                view.status = TrainingStatus::Failed;
                view.error = Some(e.public_message());
                view.updated_at_ms = now_ms();
                self.inner
                    .store
                    .upsert_training_leased(&record(&view, &request), &me)
                    .await?;
                return Err(e);
            }
        };
        // A run again from the start: what a dead runner had done is redone.
        view.status = TrainingStatus::Running;
        view.done = 0;
        view.curve.clear();
        view.updated_at_ms = now_ms();
        let (tx, _) = watch::channel(view);
        self.inner
            .trainings
            .jobs
            .write()
            .expect("lock")
            .insert(id.to_string(), tx.clone());
        let store = self.inner.store.clone();
        let write = |tx: &watch::Sender<TrainingView>| {
            let rec = record(&tx.borrow(), &request);
            let (store, me) = (store.clone(), me.clone());
            async move { store.upsert_training_leased(&rec, &me).await }
        };
        if !write(&tx).await? {
            return Err(AppError::internal(format!(
                "training {id}: lease lost before it started"
            )));
        }
        let progress_tx = tx.clone();
        let app = self.clone();
        let mut work = tokio::task::spawn_blocking(move || {
            let (mut d, mut i) = (defender, invader);
            // A cancel, or a server stop: the run ends within a chunk of iterations.
            let stop =
                || progress_tx.borrow().status == TrainingStatus::Cancelling || app.is_stopping();
            let progress = &mut |done, curve: &[_]| {
                progress_tx.send_modify(|v| {
                    v.done = done;
                    if curve.len() > v.curve.len() {
                        v.curve.extend_from_slice(&curve[v.curve.len()..]);
                    }
                });
            };
            let run = train_until(&game, &mut d, &mut i, &config, progress, &stop)?;
            let policies = [
                trained_policy(&d, &game, &config),
                trained_policy(&i, &game, &config),
            ];
            Some((run, policies))
        });
        // Progress reaches the store (and the other replicas) every second.
        let joined = loop {
            tokio::select! {
                joined = &mut work => break joined,
                _ = tokio::time::sleep(PROGRESS_EVERY) => {
                    tx.send_modify(|v| v.updated_at_ms = now_ms());
                    if let Err(e) = write(&tx).await {
                        tracing::warn!(training = %id, error = %e, "could not store a training's progress");
                    }
                }
            }
        };
        drop(permit);
        let outcome = match joined {
            Ok(None) if self.is_stopping() => {
                // A server stop: the job stays running in the store, and the next start
                // (or another replica) takes it from there.
                return Ok(());
            }
            // Cancelled: stopped early, or (the cancel came as the last chunk ended)
            // finished; either way it stores no policy.
            Ok(None) | Ok(Some(_)) if tx.borrow().status == TrainingStatus::Cancelling => {
                tx.send_modify(|v| {
                    v.status = TrainingStatus::Cancelled;
                    v.updated_at_ms = now_ms();
                });
                write(&tx).await?;
                return Ok(());
            }
            Ok(None) => {
                return Err(AppError::internal(format!(
                    "training {id}: stopped without a cancel or a server stop"
                )));
            }
            Ok(Some((run, [dp, ip]))) => {
                let stored = async {
                    let d = self
                        .store_policy_once(
                            format!("trainings/{id}/defender/{}", dp.meta.algorithm),
                            dp,
                        )
                        .await?;
                    let i = self
                        .store_policy_once(
                            format!("trainings/{id}/invader/{}", ip.meta.algorithm),
                            ip,
                        )
                        .await?;
                    Ok::<_, AppError>((d, i))
                }
                .await;
                stored.map(|ids| (run, ids))
            }
            Err(e) => Err(AppError::internal(format!("training panicked: {e}"))),
        };
        tx.send_modify(|v| {
            v.updated_at_ms = now_ms();
            match &outcome {
                Ok((run, (d, i))) => {
                    v.status = TrainingStatus::Finished;
                    v.done = v.iterations;
                    v.curve = run.curve.clone();
                    v.defender_policy = Some(d.clone());
                    v.invader_policy = Some(i.clone());
                }
                Err(e) => {
                    tracing::error!(training = %v.id, error = %e, "training failed");
                    v.status = TrainingStatus::Failed;
                    v.error = Some(e.public_message());
                }
            }
        });
        match write(&tx).await {
            Ok(true) => {}
            Ok(false) => {
                tracing::warn!(training = %id, "another replica holds this training now; its result is that one's to store");
            }
            Err(e) => {
                tracing::error!(training = %id, error = %e, "could not store a finished training")
            }
        }
        Ok(())
    }

    /// The game, both learners and the loop's configuration of a stored training request.
    async fn plan(
        &self,
        rec: &TrainingRecord,
    ) -> Result<(Game, AnyLearner, AnyLearner, TrainConfig), AppError> {
        let req: serde_json::Value = serde_json::from_str(&rec.request)
            .map_err(|e| AppError::internal(format!("stored training {}: {e}", rec.id)))?;
        let field = |k: &str| {
            req[k]
                .as_u64()
                .ok_or_else(|| AppError::internal(format!("stored training {}: no {k}", rec.id)))
        };
        let spec: crate::game::GameSpec = serde_json::from_value(req["game"].clone())
            .map_err(|e| AppError::internal(format!("stored training {}: {e}", rec.id)))?;
        let learner = |k: &str| {
            serde_json::from_value::<LearnerSpec>(req[k].clone())
                .map_err(|e| AppError::internal(format!("stored training {}: {e}", rec.id)))
        };
        let (ds, is) = (learner("defender")?, learner("invader")?);
        let game = Game::new(spec.clone());
        let nash = if [&ds, &is]
            .iter()
            .any(|s| s.algorithm == crate::learn::Algorithm::Nash)
        {
            Some(self.nash(&spec).await?)
        } else {
            None
        };
        let defender = build_learner(&game, Role::Defender, &ds, nash.as_deref()).map_err(|e| {
            AppError::unprocessable(ErrorCode::InvalidLearner, format!("defender: {e}"))
        })?;
        let invader = build_learner(&game, Role::Invader, &is, nash.as_deref()).map_err(|e| {
            AppError::unprocessable(ErrorCode::InvalidLearner, format!("invader: {e}"))
        })?;
        // Tests are exact (NashConv from best responses) whenever the server would solve
        // the game on request.
        let exact = game.live_states().count() <= self.inner.config.max_solve_states;
        let config = TrainConfig {
            iterations: field("iterations")?,
            seed: field("seed")?,
            random_starts: false,
            eval_every: field("eval_every")?,
            eval_at: Vec::new(),
            eval_episodes: field("eval_episodes")? as u32,
            learn_max_steps: None,
            exact,
        };
        Ok((game, defender, invader, config))
    }

    /// A training job: live from memory, or from the store after a restart.
    pub async fn get_training(&self, id: &str) -> Result<TrainingView, AppError> {
        if let Some(tx) = self.inner.trainings.job(id) {
            return Ok(tx.borrow().clone());
        }
        let rec = self
            .inner
            .store
            .get_training(id)
            .await
            .map_err(|e| match e {
                crate::store::StoreError::NotFound(_) => training_not_found(id),
                e => e.into(),
            })?;
        view_of_record(&rec)
    }

    /// Every training job, oldest first.
    pub async fn list_trainings(&self) -> Result<Vec<TrainingView>, AppError> {
        let mut out = Vec::new();
        for rec in self.inner.store.list_trainings().await? {
            match self.inner.trainings.job(&rec.id) {
                Some(tx) => out.push(tx.borrow().clone()),
                None => out.push(view_of_record(&rec)?),
            }
        }
        Ok(out)
    }

    /// Follows a job: the receiver sees every progress update until it finishes.
    pub async fn watch_training(
        &self,
        id: &str,
    ) -> Result<watch::Receiver<TrainingView>, AppError> {
        if let Some(tx) = self.inner.trainings.job(id) {
            return Ok(tx.subscribe());
        }
        // A job that is over, queued, or running on another replica: its stored state,
        // followed (until it is over) through this replica's job once it claims it, else
        // through the store.
        let view = self.get_training(id).await?;
        let over = view.status.is_final();
        let (tx, rx) = watch::channel(view);
        if !over {
            let (app, id) = (self.clone(), id.to_string());
            tokio::spawn(async move { app.relay_training(&id, tx).await });
        }
        Ok(rx)
    }

    /// Feeds `tx` with the training's state until it is over or nobody watches.
    async fn relay_training(&self, id: &str, tx: watch::Sender<TrainingView>) {
        while !tx.is_closed() {
            let local = self.inner.trainings.job(id).map(|j| j.subscribe());
            if let Some(mut job) = local {
                loop {
                    let v = job.borrow_and_update().clone();
                    let over = v.status.is_final();
                    tx.send_replace(v);
                    if over {
                        return;
                    }
                    tokio::select! {
                        changed = job.changed() => if changed.is_err() { break },
                        _ = tx.closed() => return,
                    }
                }
            }
            match self.get_training(id).await {
                Ok(v) => {
                    let over = v.status.is_final();
                    tx.send_if_modified(|old| {
                        let new = *old != v;
                        *old = v;
                        new
                    });
                    if over {
                        return;
                    }
                }
                Err(_) => return,
            }
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
    }
}

fn training_not_found(id: &str) -> AppError {
    AppError::not_found(ErrorCode::TrainingNotFound, format!("no training {id:?}"))
}

fn view_of_record(rec: &TrainingRecord) -> Result<TrainingView, AppError> {
    let req: serde_json::Value =
        serde_json::from_str(&rec.request).map_err(|e| AppError::internal(e.to_string()))?;
    let spec: crate::game::GameSpec = serde_json::from_value(req["game"].clone())
        .map_err(|e| AppError::internal(e.to_string()))?;
    let spec_of = |k: &str| {
        serde_json::from_value::<LearnerSpec>(req[k].clone())
            .map_err(|e| AppError::internal(e.to_string()))
    };
    Ok(TrainingView {
        id: rec.id.clone(),
        status: rec
            .status
            .parse()
            .map_err(|e: String| AppError::internal(format!("stored training {}: {e}", rec.id)))?,
        game: game_name(&spec),
        defender: spec_of("defender")?,
        invader: spec_of("invader")?,
        iterations: rec.total,
        seed: req["seed"].as_u64().unwrap_or(0),
        done: rec.done,
        curve: rec
            .curve
            .as_deref()
            .map(serde_json::from_str)
            .transpose()
            .map_err(|e| AppError::internal(e.to_string()))?
            .unwrap_or_default(),
        defender_policy: rec.defender_policy.clone(),
        invader_policy: rec.invader_policy.clone(),
        error: rec.error.clone(),
        created_at_ms: rec.created_at_ms,
        updated_at_ms: rec.updated_at_ms,
    })
}
