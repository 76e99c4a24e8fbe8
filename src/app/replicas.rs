//! Replicas: several `territory serve` processes on one database, coordinated by it alone.
//!
//! Each process is a replica with a random id and a liveness lease it renews every third
//! of the lease length (`--lease-ms`, 10 s by default). Every renewal is also when the
//! replica
//! - extends the leases of the work it runs (trainings, tournaments it coordinates, the
//!   batches it holds) and notices any it lost (another replica took it after a pause
//!   longer than the lease: it stops that work without writing);
//! - marks `interrupted` the open matches of replicas whose liveness lease has expired
//!   (never those of a live replica: a match lives in its owner's memory);
//! - loads the policies other replicas stored (uploads, trained ones), when the stored
//!   count differs from its own;
//! - claims work nobody holds: queued trainings and tournament pairings, and trainings,
//!   pairings and tournaments whose runner's lease expired. A claimed training starts
//!   again from its seed, so its result is the one an uninterrupted run gives; a claimed
//!   pairing is played from its seed, stored once; a claimed tournament resumes from its
//!   stored pairings, as after a restart.
//!
//! A SQLite file has one server (its file lock): the same code runs with one replica, which
//! at its start drops the leases a previous process left, so that it resumes their work at
//! once.
//!
//! A request for something another live replica holds in memory (an open match with remote
//! seats, a batch, the entrant sessions of a tournament) is answered `elsewhere`, naming the
//! owner's advertised addresses (`--advertise-http`, `--advertise-grpc`; by default the
//! addresses the server is bound to).

use std::collections::HashSet;
use std::sync::Mutex;
use std::time::Duration;

use tokio::sync::Notify;

use super::error::AppError;
use super::{App, Owner, now_ms, random_hex};
use crate::states::MatchStatus;
use crate::store::{LeaseKind, ReplicaRecord, Work};

/// How a server takes part in a deployment of several on one database.
#[derive(Clone, Debug)]
pub struct ReplicaConfig {
    /// How long a lease lasts without renewal; renewals come every third of it.
    pub lease: Duration,
    /// The REST base URL other replicas send clients to (`http://host:port`); the bound
    /// address when absent.
    pub advertise_http: Option<String>,
    /// The gRPC address other replicas send clients to (`host:port`); the bound address
    /// when absent.
    pub advertise_grpc: Option<String>,
    /// The host other replicas send clients to, with the bound ports, for whichever of the
    /// two addresses above is absent.
    pub advertise_host: Option<String>,
}

impl Default for ReplicaConfig {
    fn default() -> Self {
        ReplicaConfig {
            lease: Duration::from_secs(10),
            advertise_http: None,
            advertise_grpc: None,
            advertise_host: None,
        }
    }
}

/// The REST base URL and the gRPC address a replica bound to `http` and `grpc` advertises
/// when none is configured: `host` with the bound ports, else the bound addresses (a
/// wildcard one as the loopback address, good for one host).
fn advertised_defaults(
    host: Option<&str>,
    http: std::net::SocketAddr,
    grpc: std::net::SocketAddr,
) -> (String, String) {
    match host {
        Some(host) => {
            let host = if host.contains(':') && !host.starts_with('[') {
                format!("[{host}]")
            } else {
                host.to_string()
            };
            (
                format!("http://{host}:{}", http.port()),
                format!("{host}:{}", grpc.port()),
            )
        }
        None => {
            let reachable = |mut a: std::net::SocketAddr| {
                if a.ip().is_unspecified() {
                    a.set_ip(std::net::Ipv4Addr::LOCALHOST.into());
                }
                a
            };
            (
                format!("http://{}", reachable(http)),
                reachable(grpc).to_string(),
            )
        }
    }
}

/// This process as a replica.
pub(crate) struct Replica {
    pub(crate) id: String,
    lease: Duration,
    started_at_ms: i64,
    /// What it advertises: REST, gRPC.
    advertised: Mutex<(Option<String>, Option<String>)>,
    /// The host advertised with the bound ports, where no address is configured.
    advertise_host: Option<String>,
    /// Wakes the renewal loop early (new work was queued here).
    pub(crate) wake: Notify,
    /// When its leases were last renewed (0: never).
    renewed_ms: std::sync::atomic::AtomicI64,
}

impl Replica {
    pub(crate) fn new(config: &ReplicaConfig) -> Replica {
        Replica {
            id: format!("r_{}", random_hex(8)),
            lease: config.lease.max(Duration::from_millis(300)),
            started_at_ms: now_ms(),
            advertised: Mutex::new((config.advertise_http.clone(), config.advertise_grpc.clone())),
            advertise_host: config.advertise_host.clone(),
            wake: Notify::new(),
            renewed_ms: std::sync::atomic::AtomicI64::new(0),
        }
    }

    /// The end of a lease taken now.
    pub(crate) fn until(&self, now_ms: i64) -> i64 {
        now_ms + self.lease.as_millis() as i64
    }

    fn record(&self) -> ReplicaRecord {
        let (http, grpc) = self.advertised.lock().expect("lock").clone();
        ReplicaRecord {
            id: self.id.clone(),
            http,
            grpc,
            started_at_ms: self.started_at_ms,
        }
    }
}

impl App {
    /// This replica's id.
    pub fn replica_id(&self) -> &str {
        &self.inner.replica.id
    }

    /// Joins the deployment: drops a previous process's leases where this server holds the
    /// database alone, and takes this replica's liveness lease.
    pub(crate) async fn register_replica(&self) -> Result<(), AppError> {
        let store = &self.inner.store;
        if !store.shared() {
            store.clear_leases().await?;
        }
        let r = &self.inner.replica;
        store
            .register_replica(&r.record(), r.until(now_ms()))
            .await?;
        Ok(())
    }

    /// Advertises the addresses the server is bound to, where the configuration names
    /// none (a wildcard address is advertised as the loopback one, good for one host).
    pub async fn advertise_bound(
        &self,
        http: std::net::SocketAddr,
        grpc: std::net::SocketAddr,
    ) -> Result<(), AppError> {
        let r = &self.inner.replica;
        let (h, g) = advertised_defaults(r.advertise_host.as_deref(), http, grpc);
        {
            let mut adv = r.advertised.lock().expect("lock");
            adv.0.get_or_insert(h);
            adv.1.get_or_insert(g);
        }
        self.inner
            .store
            .register_replica(&r.record(), r.until(now_ms()))
            .await?;
        Ok(())
    }

    /// The replica `id` as an owner to send clients to, when it is another live one.
    pub(crate) async fn live_owner(&self, id: &str) -> Result<Option<Owner>, AppError> {
        if id == self.inner.replica.id || !self.inner.store.shared() {
            return Ok(None);
        }
        let alive = self
            .inner
            .store
            .lease(LeaseKind::Replica, id)
            .await?
            .is_some_and(|l| l.owner == id && l.until_ms >= now_ms());
        if !alive {
            return Ok(None);
        }
        let rec = match self.inner.store.get_replica(id).await {
            Ok(r) => r,
            Err(crate::store::StoreError::NotFound(_)) => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        Ok(Some(Owner {
            replica: rec.id,
            http: rec.http,
            grpc: rec.grpc,
        }))
    }

    /// The other live replica that holds (`kind`, `id`) under a live lease, if any.
    pub(crate) async fn holder(
        &self,
        kind: LeaseKind,
        id: &str,
    ) -> Result<Option<Owner>, AppError> {
        if !self.inner.store.shared() {
            return Ok(None);
        }
        match self.inner.store.lease(kind, id).await? {
            Some(l) if l.owner != self.inner.replica.id && l.until_ms >= now_ms() => {
                self.live_owner(&l.owner).await
            }
            _ => Ok(None),
        }
    }

    /// Takes this replica's lease on (`kind`, `id`); whether it holds it.
    pub(crate) async fn take_lease(&self, kind: LeaseKind, id: &str) -> Result<bool, AppError> {
        let now = now_ms();
        let r = &self.inner.replica;
        Ok(self
            .inner
            .store
            .take_lease(kind, id, &r.id, now, r.until(now))
            .await?)
    }

    /// Gives this replica's lease on (`kind`, `id`) up (logged, not returned, on failure:
    /// an unreleased lease only expires).
    pub(crate) async fn release_lease(&self, kind: LeaseKind, id: &str) {
        if let Err(e) = self
            .inner
            .store
            .release_lease(kind, id, &self.inner.replica.id)
            .await
        {
            tracing::warn!(kind = kind.name(), id, error = %e, "could not release a lease");
        }
    }

    /// Renews, reaps and claims every third of a lease until the server stops; the first
    /// round before it returns (a restarted server resumes its tournaments before it serves).
    pub(crate) async fn start_replica_loop(&self) {
        if let Err(e) = self.replica_tick().await {
            tracing::warn!(error = %e, "replica lease renewal failed; retrying");
        }
        let app = self.clone();
        tokio::spawn(async move {
            let period = app.inner.replica.lease / 3;
            loop {
                tokio::select! {
                    _ = tokio::time::sleep(period) => {}
                    _ = app.inner.replica.wake.notified() => {}
                }
                if app.inner.stopping.load(std::sync::atomic::Ordering::SeqCst) {
                    return;
                }
                if let Err(e) = app.replica_tick().await {
                    tracing::warn!(error = %e, "replica lease renewal failed; retrying");
                }
            }
        });
        // Pairings queued by any replica's tournament are heard as a change of it: a
        // free pairing worker claims them at once.
        let app = self.clone();
        let mut changes = self.inner.store.tournament_changes();
        tokio::spawn(async move {
            loop {
                if let Err(tokio::sync::broadcast::error::RecvError::Closed) = changes.recv().await
                {
                    return;
                }
                while changes.try_recv().is_ok() {}
                if app.inner.stopping.load(std::sync::atomic::Ordering::SeqCst) {
                    return;
                }
                if app.is_ready()
                    && app.inner.pairing_workers.available_permits() > 0
                    && let Err(e) = app.claim_pairings().await
                {
                    tracing::warn!(error = %e, "could not claim queued pairings");
                }
            }
        });
    }

    /// One renewal: leases, lost work, orphaned matches, new claims.
    async fn replica_tick(&self) -> Result<(), AppError> {
        let store = &self.inner.store;
        let r = &self.inner.replica;
        let now = now_ms();
        // Work that started after this snapshot took its lease after the renewal's read.
        let tournaments = self.live_tournament_ids();
        let trainings = self.training_job_ids();
        let held: HashSet<(String, String)> = store
            .renew_leases(&r.id, r.until(now))
            .await?
            .into_iter()
            .collect();
        if !held.contains(&(LeaseKind::Replica.name().to_string(), r.id.clone())) {
            tracing::warn!(replica = %r.id, "this replica's lease had been lost; taking it again");
            store.register_replica(&r.record(), r.until(now)).await?;
        }

        let holds =
            |kind: LeaseKind, id: &str| held.contains(&(kind.name().to_string(), id.to_string()));
        self.drop_lost_tournaments(|id| {
            !tournaments.contains(id) || holds(LeaseKind::Tournament, id)
        });
        self.mark_lost_trainings(|id| !trainings.contains(id) || holds(LeaseKind::Training, id));
        // After the lost tournaments stopped: a pairing match ended here is not theirs to
        // store.
        // `now` is when the previous lease's end was computed from, and this renewal
        // landed before the clock read below.
        let last = r.renewed_ms.swap(now, std::sync::atomic::Ordering::SeqCst);
        let lease_ms = r.lease.as_millis() as i64;
        if store.shared() && last > 0 && now_ms() - last > lease_ms {
            // Presumed dead meanwhile: the others may have marked its matches interrupted.
            let n = self.end_matches_interrupted_elsewhere().await?;
            tracing::warn!(
                paused_ms = now_ms() - last,
                matches = n,
                "this replica's lease expired before it was renewed; the matches others marked interrupted meanwhile ended here"
            );
        }
        if store.shared() {
            let n = store
                .interrupt_orphaned_matches(&r.id, MatchStatus::Interrupted.name(), now)
                .await?;
            if n > 0 {
                tracing::warn!(
                    matches = n,
                    "marked the open matches of a dead replica interrupted"
                );
            }
        }
        if !self.is_ready() {
            return Ok(());
        }
        if store.shared() && store.count_policies().await? as usize != self.policy_count() {
            // Uploaded or trained on another replica: load them here too.
            let n = self.refresh_policies().await?;
            if n > 0 {
                tracing::info!(policies = n, "loaded policies stored by other replicas");
            }
        }
        self.claim_trainings().await?;
        self.claim_tournaments().await?;
        self.claim_pairings().await?;
        Ok(())
    }

    /// Claims queued or abandoned trainings while a training worker is free here.
    pub(crate) async fn claim_trainings(&self) -> Result<(), AppError> {
        let r = &self.inner.replica;
        while let Some(permit) = self.inner.trainings.try_permit() {
            let now = now_ms();
            let Some(id) = self
                .inner
                .store
                .claim_work(Work::Training, &r.id, now, r.until(now))
                .await?
            else {
                break;
            };
            tracing::info!(training = %id, "claimed a training");
            self.run_training(id, permit);
        }
        Ok(())
    }

    /// Claims tournaments nobody coordinates while fewer than the limit run here.
    async fn claim_tournaments(&self) -> Result<(), AppError> {
        let r = &self.inner.replica;
        while self.inner.tournaments.running() < self.inner.config.max_running_tournaments {
            let now = now_ms();
            let Some(id) = self
                .inner
                .store
                .claim_work(Work::Tournament, &r.id, now, r.until(now))
                .await?
            else {
                break;
            };
            // Policies another replica stored (learner entrants trained there) first.
            self.refresh_policies().await?;
            if let Err(e) = self.resume_tournament(&id).await {
                tracing::error!(tournament = %id, error = %e, "could not resume a claimed tournament");
                self.release_lease(LeaseKind::Tournament, &id).await;
                return Err(e);
            }
        }
        Ok(())
    }

    /// Expires every lease of this replica (an orderly stop: others take its work at once).
    pub(crate) async fn leave(&self) {
        let r = &self.inner.replica;
        if let Err(e) = self.inner.store.renew_leases(&r.id, 0).await {
            tracing::warn!(error = %e, "could not give this replica's leases up");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::advertised_defaults;

    #[test]
    fn a_replica_advertises_its_host_with_the_bound_ports_or_the_bound_addresses() {
        let http = "0.0.0.0:8080".parse().unwrap();
        let grpc = "0.0.0.0:50051".parse().unwrap();
        assert_eq!(
            advertised_defaults(Some("10.0.0.5"), http, grpc),
            ("http://10.0.0.5:8080".into(), "10.0.0.5:50051".into())
        );
        assert_eq!(
            advertised_defaults(Some("replica-2.internal"), http, grpc),
            (
                "http://replica-2.internal:8080".into(),
                "replica-2.internal:50051".into()
            )
        );
        assert_eq!(
            advertised_defaults(Some("fd00::5"), http, grpc),
            ("http://[fd00::5]:8080".into(), "[fd00::5]:50051".into())
        );
        // No host: the bound addresses, a wildcard one as the loopback address.
        assert_eq!(
            advertised_defaults(None, http, grpc),
            ("http://127.0.0.1:8080".into(), "127.0.0.1:50051".into())
        );
        let bound = "192.168.1.7:9000".parse().unwrap();
        assert_eq!(
            advertised_defaults(None, bound, grpc),
            ("http://192.168.1.7:9000".into(), "127.0.0.1:50051".into())
        );
    }
}
