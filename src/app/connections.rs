//! The connections one replica holds, on both ports together: at most
//! [`ConnectionLimits::max`] in all and [`Limits::connections_per_address`] from one
//! client address, plus [`ConnectionLimits::health_slots`] more that serve health checks
//! only, so that an operator's probe still answers while the server is full. The front
//! ends ask [`Connections::admit`] for every accepted connection and hold the [`Slot`] it
//! gives for as long as the connection lives; a refused connection is closed at once.
//!
//! The per-address count uses the connection's peer: a trusted proxy's connections count
//! only against the total (the address it forwards is known per request, not per
//! connection).
//!
//! [`Limits::connections_per_address`]: super::Limits::connections_per_address

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::error::{AppError, ErrorCode, ErrorKind};

/// The limits on connections, with their defaults in [`ConnectionLimits::default`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConnectionLimits {
    /// Connections at most, both ports together (`None`: no limit).
    pub max: Option<usize>,
    /// Connections past `max` that serve only `/healthz`, `/readyz` and gRPC health.
    pub health_slots: usize,
    /// How long a new connection may take to send its first request's head (REST) or
    /// the HTTP/2 preface (gRPC), and how long an HTTP/1 connection may sit idle between
    /// requests, before it is closed.
    pub header_read_timeout: Duration,
}

/// Connections a replica holds by default, both ports together.
pub const MAX_CONNECTIONS: usize = 8192;

/// Connections one client address may hold by default.
pub const CONNECTIONS_PER_ADDRESS: usize = 256;

/// Connections kept for health checks by default.
pub const HEALTH_SLOTS: usize = 16;

/// The default header-read timeout.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);

impl Default for ConnectionLimits {
    fn default() -> Self {
        ConnectionLimits {
            max: Some(MAX_CONNECTIONS),
            health_slots: HEALTH_SLOTS,
            header_read_timeout: HEADER_READ_TIMEOUT,
        }
    }
}

/// What an accepted connection may do.
#[derive(Debug)]
pub enum Admission {
    /// Serve it.
    Admitted(Slot),
    /// Serve health checks only: the server holds its most connections.
    HealthOnly(Slot),
    /// Close it, saying why.
    Refused(String),
}

/// The count of connections, shared by both front ends.
#[derive(Debug)]
pub struct Connections {
    limits: ConnectionLimits,
    per_address: Option<usize>,
    trusted: Vec<IpAddr>,
    held: Mutex<Held>,
    /// Health-only connections open now: when none is, [`Connections::is_health_only`]
    /// answers without the lock.
    health_only: AtomicUsize,
}

#[derive(Debug, Default)]
struct Held {
    /// Connections served in full.
    full: usize,
    /// Connections served for health checks only.
    health: usize,
    by_address: HashMap<IpAddr, usize>,
    /// The peers of health-only connections (a peer may hold one on each port).
    health_only: HashMap<SocketAddr, usize>,
}

impl Connections {
    /// Counts connections under `limits`, at most `per_address` from one address other
    /// than the `trusted` proxies.
    pub fn new(
        limits: ConnectionLimits,
        per_address: Option<usize>,
        trusted: Vec<IpAddr>,
    ) -> Arc<Connections> {
        Arc::new(Connections {
            limits,
            per_address,
            trusted,
            held: Mutex::new(Held::default()),
            health_only: AtomicUsize::new(0),
        })
    }

    /// The limits this count applies.
    pub fn limits(&self) -> &ConnectionLimits {
        &self.limits
    }

    /// Counts a connection from `peer`, or refuses it.
    pub fn admit(self: &Arc<Self>, peer: SocketAddr) -> Admission {
        let ip = peer.ip();
        let mut held = self
            .held
            .lock()
            .expect("the connection count is never poisoned");
        let from_address = held.by_address.get(&ip).copied().unwrap_or(0);
        if let Some(most) = self.per_address
            && !self.trusted.contains(&ip)
            && from_address >= most
        {
            return Admission::Refused(format!(
                "this client address holds {from_address} connections, the most one address may \
                 hold (--max-connections-per-address): reuse one, or close some"
            ));
        }
        let health_only = match self.limits.max {
            Some(max) if held.full >= max => {
                if held.health >= self.limits.health_slots {
                    return Admission::Refused(format!(
                        "the server holds its most connections ({max}, --max-connections, and \
                         {} for health checks): retry later",
                        self.limits.health_slots
                    ));
                }
                true
            }
            _ => false,
        };
        *held.by_address.entry(ip).or_insert(0) += 1;
        if health_only {
            held.health += 1;
            *held.health_only.entry(peer).or_insert(0) += 1;
            self.health_only.fetch_add(1, Ordering::Relaxed);
        } else {
            held.full += 1;
        }
        let slot = Slot {
            connections: self.clone(),
            peer,
            health_only,
        };
        if health_only {
            Admission::HealthOnly(slot)
        } else {
            Admission::Admitted(slot)
        }
    }

    /// Whether the connection from `peer` serves health checks only.
    pub fn is_health_only(&self, peer: SocketAddr) -> bool {
        self.health_only.load(Ordering::Relaxed) > 0
            && self
                .held
                .lock()
                .expect("the connection count is never poisoned")
                .health_only
                .contains_key(&peer)
    }

    /// Connections held now, in all (health-only ones included).
    pub fn open(&self) -> usize {
        let held = self
            .held
            .lock()
            .expect("the connection count is never poisoned");
        held.full + held.health
    }

    fn release(&self, slot: &Slot) {
        let mut held = self
            .held
            .lock()
            .expect("the connection count is never poisoned");
        let ip = slot.peer.ip();
        if let Some(n) = held.by_address.get_mut(&ip) {
            *n -= 1;
            if *n == 0 {
                held.by_address.remove(&ip);
            }
        }
        if !slot.health_only {
            held.full -= 1;
        } else {
            held.health -= 1;
            self.health_only.fetch_sub(1, Ordering::Relaxed);
            if let Some(n) = held.health_only.get_mut(&slot.peer) {
                *n -= 1;
                if *n == 0 {
                    held.health_only.remove(&slot.peer);
                }
            }
        }
    }
}

/// One counted connection: released when dropped.
#[derive(Debug)]
pub struct Slot {
    connections: Arc<Connections>,
    peer: SocketAddr,
    health_only: bool,
}

impl Slot {
    /// Whether this connection serves health checks only.
    pub fn health_only(&self) -> bool {
        self.health_only
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.connections.release(self);
    }
}

/// 503 `too_many_connections`: what a refused connection, or a request other than a
/// health check on a health-only one, is answered.
pub fn too_many_connections(message: impl Into<String>) -> AppError {
    AppError {
        retry_after: Some(Duration::from_secs(1)),
        ..AppError::new(
            ErrorKind::Unavailable,
            ErrorCode::TooManyConnections,
            message,
        )
    }
}

/// What a health-only connection answers a request that is not a health check.
pub const HEALTH_ONLY: &str = "the server holds its most connections: this connection serves \
     health checks only (/healthz, /readyz, grpc.health.v1.Health); retry on a new one later";

/// The paths a health-only connection serves.
pub fn is_health_check(path: &str) -> bool {
    matches!(path, "/healthz" | "/readyz") || path.starts_with("/grpc.health.v1.Health/")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peer(ip: [u8; 4], port: u16) -> SocketAddr {
        SocketAddr::from((ip, port))
    }

    fn gate(max: usize, slots: usize, per_address: Option<usize>) -> Arc<Connections> {
        Connections::new(
            ConnectionLimits {
                max: Some(max),
                health_slots: slots,
                header_read_timeout: HEADER_READ_TIMEOUT,
            },
            per_address,
            vec![IpAddr::from([10, 0, 0, 1])],
        )
    }

    #[test]
    fn past_the_limit_come_the_health_slots_then_refusals() {
        let g = gate(3, 2, None);
        let mut kept = Vec::new();
        for port in 0..3 {
            let Admission::Admitted(s) = g.admit(peer([1, 1, 1, 1], port)) else {
                panic!("connection {port} of 3 is admitted")
            };
            kept.push(s);
        }
        for port in 3..5 {
            let Admission::HealthOnly(s) = g.admit(peer([1, 1, 1, 1], port)) else {
                panic!("connection {port} takes a health slot")
            };
            assert!(g.is_health_only(peer([1, 1, 1, 1], port)));
            kept.push(s);
        }
        assert!(matches!(
            g.admit(peer([2, 2, 2, 2], 9)),
            Admission::Refused(m) if m.contains("--max-connections")
        ));
        assert_eq!(g.open(), 5);
        // One full connection ends: the next one is served in full, and the health-only
        // connections stay what they were.
        kept.remove(0);
        assert!(matches!(
            g.admit(peer([2, 2, 2, 2], 9)),
            Admission::Admitted(_)
        ));
        assert!(g.is_health_only(peer([1, 1, 1, 1], 3)));
        drop(kept);
        assert_eq!(g.open(), 0);
        assert!(!g.is_health_only(peer([1, 1, 1, 1], 3)));
    }

    #[test]
    fn one_address_is_capped_and_a_trusted_proxy_is_not() {
        let g = gate(100, 0, Some(2));
        let a = [
            g.admit(peer([1, 1, 1, 1], 1)),
            g.admit(peer([1, 1, 1, 1], 2)),
        ];
        assert!(a.iter().all(|x| matches!(x, Admission::Admitted(_))));
        assert!(matches!(
            g.admit(peer([1, 1, 1, 1], 3)),
            Admission::Refused(m) if m.contains("--max-connections-per-address")
        ));
        assert!(matches!(
            g.admit(peer([1, 1, 1, 2], 3)),
            Admission::Admitted(_)
        ));
        let proxy: Vec<_> = (0..5).map(|p| g.admit(peer([10, 0, 0, 1], p))).collect();
        assert!(proxy.iter().all(|x| matches!(x, Admission::Admitted(_))));
        drop(a);
        assert!(matches!(
            g.admit(peer([1, 1, 1, 1], 3)),
            Admission::Admitted(_)
        ));
    }

    #[test]
    fn health_checks_are_the_health_paths_only() {
        assert!(is_health_check("/healthz"));
        assert!(is_health_check("/readyz"));
        assert!(is_health_check("/grpc.health.v1.Health/Check"));
        assert!(!is_health_check("/v1/matches"));
        assert!(!is_health_check("/healthz/x"));
        assert!(!is_health_check("/territory.v1.Matches/Play"));
    }
}
