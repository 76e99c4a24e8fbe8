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
use super::states::TrainingStatus;
use super::views::TrainingView;
use super::{App, AppConfig, GameInput, game_name, now_ms, random_hex};
use crate::game::{Game, Role};
use crate::learn::{LearnerSpec, TrainConfig, build_learner, train, trained_policy};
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

pub(crate) struct Trainings {
    jobs: RwLock<HashMap<String, watch::Sender<TrainingView>>>,
    workers: Arc<Semaphore>,
    active: Arc<AtomicUsize>,
    capacity: usize,
}

impl Trainings {
    pub(crate) fn new(config: &AppConfig) -> Trainings {
        Trainings {
            jobs: RwLock::new(HashMap::new()),
            workers: Arc::new(Semaphore::new(config.training_workers.max(1))),
            active: Arc::new(AtomicUsize::new(0)),
            capacity: config.training_workers.max(1) + config.training_queue,
        }
    }

    /// A worker slot (tournaments train their learner entrants on the same workers).
    pub(crate) async fn permit(&self) -> Option<tokio::sync::OwnedSemaphorePermit> {
        self.workers.clone().acquire_owned().await.ok()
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
    ) -> Result<TrainingView, AppError> {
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
        let eval_every = req.eval_every.unwrap_or((req.iterations / 10).max(1));
        let eval_episodes = req.eval_episodes.unwrap_or(200);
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
            Some(self.nash(&spec).await?)
        } else {
            None
        };
        // Build both players now so that bad parameters are refused before queueing.
        let defender = build_learner(&game, Role::Defender, &req.defender, nash.as_deref())
            .map_err(|e| {
                AppError::unprocessable(ErrorCode::InvalidLearner, format!("defender: {e}"))
            })?;
        let invader =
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
        })
        .to_string();
        if let Err(e) = self
            .inner
            .store
            .upsert_training(&record(&view, &request))
            .await
        {
            t.active.fetch_sub(1, Ordering::SeqCst);
            return Err(e.into());
        }
        let (tx, _) = watch::channel(view.clone());
        t.jobs.write().expect("lock").insert(id.clone(), tx.clone());
        // Tests are exact (NashConv from best responses) whenever the server would solve
        // the game on request.
        let exact = game.live_states().count() <= cfg.max_solve_states;
        let config = TrainConfig {
            iterations: req.iterations,
            seed,
            random_starts: false,
            eval_every,
            eval_at: Vec::new(),
            eval_episodes,
            learn_max_steps: None,
            exact,
        };
        let app = self.clone();
        tokio::spawn(async move {
            let _held = held;
            let permit = app.inner.trainings.workers.clone().acquire_owned().await;
            tx.send_modify(|v| {
                v.status = TrainingStatus::Running;
                v.updated_at_ms = now_ms();
            });
            let rec = record(&tx.borrow(), &request);
            let _ = app.inner.store.upsert_training(&rec).await;
            let progress_tx = tx.clone();
            let joined = tokio::task::spawn_blocking(move || {
                let (mut d, mut i) = (defender, invader);
                let run = train(&game, &mut d, &mut i, &config, &mut |done, curve| {
                    progress_tx.send_modify(|v| {
                        v.done = done;
                        if curve.len() > v.curve.len() {
                            v.curve.extend_from_slice(&curve[v.curve.len()..]);
                        }
                    });
                });
                let policies = [
                    trained_policy(&d, &game, &config),
                    trained_policy(&i, &game, &config),
                ];
                (run, policies)
            })
            .await;
            drop(permit);
            let outcome = match joined {
                Ok((run, [dp, ip])) => {
                    let stored = async {
                        let d = app
                            .store_policy(
                                format!("trainings/{id}/defender/{}", dp.meta.algorithm),
                                dp,
                                false,
                            )
                            .await?;
                        let i = app
                            .store_policy(
                                format!("trainings/{id}/invader/{}", ip.meta.algorithm),
                                ip,
                                false,
                            )
                            .await?;
                        Ok::<_, AppError>((d.id, i.id))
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
            let rec = record(&tx.borrow(), &request);
            if let Err(e) = app.inner.store.upsert_training(&rec).await {
                tracing::error!(error = %e, "could not store a finished training");
            }
            // The store has the final state now; followers keep their receivers.
            app.inner
                .trainings
                .jobs
                .write()
                .expect("lock")
                .remove(&rec.id);
            app.inner.trainings.active.fetch_sub(1, Ordering::SeqCst);
        });
        Ok(view)
    }

    /// A training job: live from memory, or from the store after a restart.
    pub async fn get_training(&self, id: &str) -> Result<TrainingView, AppError> {
        if let Some(tx) = self.inner.trainings.jobs.read().expect("lock").get(id) {
            return Ok(tx.borrow().clone());
        }
        let rec = self
            .inner
            .store
            .get_training(id)
            .await
            .map_err(|e| match e {
                crate::store::StoreError::NotFound(_) => {
                    AppError::not_found(ErrorCode::TrainingNotFound, format!("no training {id:?}"))
                }
                e => e.into(),
            })?;
        view_of_record(&rec)
    }

    /// Every training job, oldest first.
    pub async fn list_trainings(&self) -> Result<Vec<TrainingView>, AppError> {
        let mut out = Vec::new();
        for rec in self.inner.store.list_trainings().await? {
            match self.inner.trainings.jobs.read().expect("lock").get(&rec.id) {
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
        if let Some(tx) = self.inner.trainings.jobs.read().expect("lock").get(id) {
            return Ok(tx.subscribe());
        }
        // A job of an earlier run: a channel that holds its final state.
        let view = self.get_training(id).await?;
        let (tx, rx) = watch::channel(view);
        drop(tx);
        Ok(rx)
    }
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
