//! The statements of both back ends, built once from one description of each table. They
//! are written with SQLite's `?` placeholders; [`Statements::numbered`] gives PostgreSQL's
//! `$1, $2, ...` form of the same text. The SQL itself is the common subset of the two
//! (`INSERT ... ON CONFLICT ... DO UPDATE SET c = excluded.c`, `LIMIT`), so one text serves
//! both.

use std::sync::LazyLock;

use super::{LeaseKind, Work};
use crate::states::{MatchStatus, TournamentStatus, TrainingStatus};

/// A table, written down once: every statement on it is built from this column list, and
/// its record type reads the same names through `sqlx::FromRow`.
pub(super) struct Table {
    name: &'static str,
    /// Every column, in the order of the record's fields; binds follow this order.
    columns: &'static [&'static str],
    /// The primary key: the conflict target of an upsert.
    key: &'static [&'static str],
}

pub(super) const POLICIES: Table = Table {
    name: "policies",
    columns: &[
        "id",
        "name",
        "game",
        "role",
        "algorithm",
        "reference",
        "exploitability",
        "hash",
        "body",
        "created_at_ms",
    ],
    key: &["id"],
};

pub(super) const TRAININGS: Table = Table {
    name: "trainings",
    columns: &[
        "id",
        "status",
        "request",
        "done",
        "total",
        "curve",
        "defender_policy",
        "invader_policy",
        "error",
        "created_at_ms",
        "updated_at_ms",
    ],
    key: &["id"],
};

pub(super) const MATCHES: Table = Table {
    name: "matches",
    columns: &[
        "id",
        "status",
        "spec",
        "summary",
        "created_at_ms",
        "updated_at_ms",
        "owner",
    ],
    key: &["id"],
};

pub(super) const EPISODES: Table = Table {
    name: "episodes",
    columns: &[
        "match_id",
        "number",
        "outcome",
        "distance",
        "steps",
        "moves",
        "created_at_ms",
    ],
    key: &["match_id", "number"],
};

pub(super) const TOURNAMENTS: Table = Table {
    name: "tournaments",
    columns: &[
        "id",
        "status",
        "spec",
        "state",
        "error",
        "created_at_ms",
        "updated_at_ms",
    ],
    key: &["id"],
};

pub(super) const PAIRINGS: Table = Table {
    name: "tournament_pairings",
    columns: &[
        "tournament_id",
        "number",
        "defender",
        "invader",
        "match_id",
        "result",
        "created_at_ms",
    ],
    key: &["tournament_id", "number"],
};

pub(super) const PAIRING_WORK: Table = Table {
    name: "pairing_work",
    columns: &[
        "id",
        "tournament_id",
        "number",
        "defender",
        "invader",
        "defender_policy",
        "invader_policy",
        "created_at_ms",
    ],
    key: &["id"],
};

pub(super) const REPLICAS: Table = Table {
    name: "replicas",
    columns: &["id", "http", "grpc", "started_at_ms"],
    key: &["id"],
};

impl Table {
    /// `SELECT <every column> FROM <table> <rest>`.
    fn select(&self, rest: &str) -> String {
        format!(
            "SELECT {} FROM {} {rest}",
            self.columns.join(", "),
            self.name
        )
    }

    /// `INSERT INTO <table> (<every column>) `, to which values follow.
    fn insert_into(&self) -> String {
        format!("INSERT INTO {} ({}) ", self.name, self.columns.join(", "))
    }

    /// An insert of one row, one placeholder a column.
    fn insert(&self) -> String {
        let marks = vec!["?"; self.columns.len()].join(", ");
        format!("{}VALUES ({marks})", self.insert_into())
    }

    /// The upsert, whose update happens only while `owner` (the last placeholder) holds
    /// the lease of kind `kind` on the row: a writer that lost its lease changes nothing.
    fn upsert_leased(&self, kind: LeaseKind) -> String {
        format!(
            "{} WHERE EXISTS (SELECT 1 FROM leases WHERE leases.kind = {} \
             AND leases.id = excluded.id AND leases.owner = ?)",
            self.upsert(),
            quoted(&[kind.name()])
        )
    }

    /// The insert, or on a key conflict an update of every other column.
    fn upsert(&self) -> String {
        let set: Vec<String> = self
            .columns
            .iter()
            .filter(|c| !self.key.contains(c))
            .map(|c| format!("{c} = excluded.{c}"))
            .collect();
        format!(
            "{} ON CONFLICT ({}) DO UPDATE SET {}",
            self.insert(),
            self.key.join(", "),
            set.join(", ")
        )
    }
}

/// Every statement of the store, built once from the tables above.
pub struct Statements {
    pub(super) insert_policy: String,
    pub(super) policy_by_id: String,
    pub(super) policy_by_name: String,
    pub(super) policies: String,
    pub(super) upsert_training: String,
    pub(super) training_by_id: String,
    pub(super) trainings: String,
    pub(super) upsert_match: String,
    pub(super) match_by_id: String,
    pub(super) newest_matches: String,
    pub(super) insert_episodes: String,
    pub(super) episodes_of_match: String,
    pub(super) upsert_tournament: String,
    pub(super) tournament_by_id: String,
    pub(super) newest_tournaments: String,
    pub(super) tournaments_with_status: String,
    pub(super) insert_pairing: String,
    pub(super) pairings_of_tournament: String,
    pub(super) upsert_training_leased: String,
    pub(super) upsert_tournament_leased: String,
    pub(super) upsert_replica: String,
    pub(super) replica_by_id: String,
    pub(super) take_lease: String,
    pub(super) renew_leases: String,
    pub(super) leases_of_owner: String,
    pub(super) release_lease: String,
    pub(super) lease_by_id: String,
    pub(super) interrupt_orphans: String,
    pub(super) insert_pairing_once: String,
    pub(super) queue_pairing: String,
    pub(super) pairing_work_by_id: String,
    pub(super) take_pairing_work: String,
    pub(super) drop_pairing_work: String,
    pub(super) withdraw_pairing_work: String,
    pub(super) close_open_matches: String,
    pub(super) interrupt_trainings: String,
    pub(super) rename_policy: String,
    pub(super) insert_token: String,
    pub(super) token_by_hash: String,
}

/// `'a', 'b'`: names as SQL string literals. Every status word and lease kind in a
/// statement comes from its enum through here, so none is written in the store's SQL.
fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("'{n}'"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The claim statement of each kind of work (binds: now, owner, until, now), in one
/// dialect's form: `lock` appended to the candidate's query as [`claim_work`] says, and
/// `form` applied to the whole (PostgreSQL's numbered placeholders).
pub struct Claims {
    training: String,
    tournament: String,
    pairing: String,
}

impl Claims {
    pub(super) fn new(lock: &str, form: fn(&str) -> String) -> Claims {
        let of = |work| form(&claim(work, lock));
        Claims {
            training: of(Work::Training),
            tournament: of(Work::Tournament),
            pairing: of(Work::Pairing),
        }
    }

    pub(super) fn of(&self, work: Work) -> &str {
        match work {
            Work::Training => &self.training,
            Work::Tournament => &self.tournament,
            Work::Pairing => &self.pairing,
        }
    }
}

fn claim(work: Work, lock: &str) -> String {
    let (table, filter) = match work {
        Work::Training => (
            "trainings",
            format!(
                "w.status IN ({})",
                quoted(&TrainingStatus::CLAIMABLE.map(TrainingStatus::name))
            ),
        ),
        Work::Tournament => (
            "tournaments",
            format!(
                "w.status IN ({})",
                quoted(&TournamentStatus::CLAIMABLE.map(TournamentStatus::name))
            ),
        ),
        Work::Pairing => ("pairing_work", "1 = 1".to_string()),
    };
    claim_work(table, work.lease(), &filter, lock)
}

/// A claim of the oldest row `w` of `table` that passes `filter` and which nobody holds a
/// live lease of kind `kind` on. Binds: now, owner, until, now. `lock` is appended to the
/// candidate's query (PostgreSQL's `FOR UPDATE SKIP LOCKED`: two claimers at once pick
/// different rows; SQLite has one writer at a time and takes none).
fn claim_work(table: &str, kind: LeaseKind, filter: &str, lock: &str) -> String {
    let kind = quoted(&[kind.name()]);
    format!(
        "WITH pick AS (SELECT w.id FROM {table} w WHERE {filter} \
         AND NOT EXISTS (SELECT 1 FROM leases l WHERE l.kind = {kind} AND l.id = w.id \
         AND l.until_ms >= ?) ORDER BY w.created_at_ms, w.id LIMIT 1 {lock}) \
         INSERT INTO leases (kind, id, owner, until_ms) SELECT {kind}, id, ?, ? FROM pick WHERE true \
         ON CONFLICT (kind, id) DO UPDATE SET owner = excluded.owner, until_ms = excluded.until_ms \
         WHERE leases.until_ms < ? RETURNING id"
    )
}

pub(super) static SQL: LazyLock<Statements> = LazyLock::new(|| Statements {
    insert_policy: POLICIES.insert(),
    policy_by_id: POLICIES.select("WHERE id = ?"),
    policy_by_name: POLICIES.select("WHERE name = ?"),
    policies: POLICIES.select("ORDER BY created_at_ms, name"),
    upsert_training: TRAININGS.upsert(),
    training_by_id: TRAININGS.select("WHERE id = ?"),
    trainings: TRAININGS.select("ORDER BY created_at_ms, id"),
    // A match marked interrupted (its replica was presumed dead) stays so: a replica
    // that wakes from a pause longer than its lease cannot write it open again.
    // Nor does a record that is over become open again: a stale `open` record (a batch
    // reset racing its close) never overwrites the final one.
    upsert_match: format!(
        "{} WHERE matches.status <> {interrupted} \
         AND (matches.status = {open} OR excluded.status <> {open})",
        MATCHES.upsert(),
        interrupted = quoted(&[MatchStatus::Interrupted.name()]),
        open = quoted(&[MatchStatus::Open.name()]),
    ),
    match_by_id: MATCHES.select("WHERE id = ?"),
    newest_matches: MATCHES.select("ORDER BY created_at_ms DESC, id DESC LIMIT ?"),
    insert_episodes: EPISODES.insert_into(),
    episodes_of_match: EPISODES.select("WHERE match_id = ? ORDER BY number"),
    upsert_tournament: TOURNAMENTS.upsert(),
    tournament_by_id: TOURNAMENTS.select("WHERE id = ?"),
    newest_tournaments: TOURNAMENTS.select("ORDER BY created_at_ms DESC, id DESC LIMIT ?"),
    tournaments_with_status: TOURNAMENTS.select("WHERE status IN ("),
    insert_pairing: PAIRINGS.insert(),
    pairings_of_tournament: PAIRINGS.select("WHERE tournament_id = ? ORDER BY number"),
    upsert_training_leased: TRAININGS.upsert_leased(LeaseKind::Training),
    upsert_tournament_leased: TOURNAMENTS.upsert_leased(LeaseKind::Tournament),
    upsert_replica: REPLICAS.upsert(),
    replica_by_id: REPLICAS.select("WHERE id = ?"),
    // Binds: kind, id, owner, until, now. Taken when free, expired, or already ours.
    take_lease: "INSERT INTO leases (kind, id, owner, until_ms) VALUES (?, ?, ?, ?) \
                 ON CONFLICT (kind, id) DO UPDATE SET owner = excluded.owner, \
                 until_ms = excluded.until_ms \
                 WHERE leases.until_ms < ? OR leases.owner = excluded.owner"
        .into(),
    renew_leases: "UPDATE leases SET until_ms = ? WHERE owner = ?".into(),
    leases_of_owner: "SELECT kind, id FROM leases WHERE owner = ? ORDER BY kind, id".into(),
    release_lease: "DELETE FROM leases WHERE kind = ? AND id = ? AND owner = ?".into(),
    lease_by_id: "SELECT kind, id, owner, until_ms FROM leases WHERE kind = ? AND id = ?".into(),
    // Binds: status, now, me, now.
    interrupt_orphans: format!(
        "UPDATE matches SET status = ?, updated_at_ms = ? \
         WHERE status = {open} AND owner IS NOT NULL AND owner <> ? \
         AND NOT EXISTS (SELECT 1 FROM leases WHERE leases.kind = {replica} \
         AND leases.id = matches.owner AND leases.until_ms >= ?)",
        open = quoted(&[MatchStatus::Open.name()]),
        replica = quoted(&[LeaseKind::Replica.name()]),
    ),
    insert_pairing_once: format!(
        "{} ON CONFLICT (tournament_id, number) DO NOTHING",
        PAIRINGS.insert()
    ),
    queue_pairing: format!("{} ON CONFLICT (id) DO NOTHING", PAIRING_WORK.insert()),
    pairing_work_by_id: PAIRING_WORK.select("WHERE id = ?"),
    // Binds: id, owner. The row goes only with its claimer's lease.
    take_pairing_work: format!(
        "DELETE FROM pairing_work WHERE id = ? AND EXISTS (SELECT 1 FROM leases \
         WHERE leases.kind = {pairing} AND leases.id = pairing_work.id \
         AND leases.owner = ?)",
        pairing = quoted(&[LeaseKind::Pairing.name()]),
    ),
    drop_pairing_work: "DELETE FROM pairing_work WHERE tournament_id = ? AND number = ?".into(),
    withdraw_pairing_work: "DELETE FROM pairing_work WHERE tournament_id = ?".into(),
    // Binds: status, now.
    close_open_matches: format!(
        "UPDATE matches SET status = ?, updated_at_ms = ? WHERE status = {}",
        quoted(&[MatchStatus::Open.name()])
    ),
    // Binds: now.
    interrupt_trainings: format!(
        "UPDATE trainings SET status = {}, updated_at_ms = ? WHERE status IN ({})",
        quoted(&[TrainingStatus::Interrupted.name()]),
        quoted(&TrainingStatus::CUT_BY_A_STOP.map(TrainingStatus::name))
    ),
    rename_policy: "UPDATE policies SET name = ? WHERE id = ?".into(),
    insert_token: "INSERT INTO tokens (hash, owner, created_at_ms) VALUES (?, ?, ?) \
                   ON CONFLICT (hash) DO NOTHING"
        .into(),
    token_by_hash: "SELECT 1 FROM tokens WHERE hash = ?".into(),
});

/// `sql` with each `?` placeholder numbered in order (`$1`, `$2`, ...), PostgreSQL's form.
pub(super) fn numbered(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len() + 16);
    let mut n = 0;
    for c in sql.chars() {
        if c == '?' {
            n += 1;
            out.push_str(&format!("${n}"));
        } else {
            out.push(c);
        }
    }
    out
}

impl Statements {
    /// The same statements with PostgreSQL's numbered placeholders.
    pub(super) fn numbered(&self) -> Statements {
        Statements {
            insert_policy: numbered(&self.insert_policy),
            policy_by_id: numbered(&self.policy_by_id),
            policy_by_name: numbered(&self.policy_by_name),
            policies: numbered(&self.policies),
            upsert_training: numbered(&self.upsert_training),
            training_by_id: numbered(&self.training_by_id),
            trainings: numbered(&self.trainings),
            upsert_match: numbered(&self.upsert_match),
            match_by_id: numbered(&self.match_by_id),
            newest_matches: numbered(&self.newest_matches),
            insert_episodes: numbered(&self.insert_episodes),
            episodes_of_match: numbered(&self.episodes_of_match),
            upsert_tournament: numbered(&self.upsert_tournament),
            tournament_by_id: numbered(&self.tournament_by_id),
            newest_tournaments: numbered(&self.newest_tournaments),
            tournaments_with_status: numbered(&self.tournaments_with_status),
            insert_pairing: numbered(&self.insert_pairing),
            pairings_of_tournament: numbered(&self.pairings_of_tournament),
            upsert_training_leased: numbered(&self.upsert_training_leased),
            upsert_tournament_leased: numbered(&self.upsert_tournament_leased),
            upsert_replica: numbered(&self.upsert_replica),
            replica_by_id: numbered(&self.replica_by_id),
            take_lease: numbered(&self.take_lease),
            renew_leases: numbered(&self.renew_leases),
            leases_of_owner: numbered(&self.leases_of_owner),
            release_lease: numbered(&self.release_lease),
            lease_by_id: numbered(&self.lease_by_id),
            interrupt_orphans: numbered(&self.interrupt_orphans),
            insert_pairing_once: numbered(&self.insert_pairing_once),
            queue_pairing: numbered(&self.queue_pairing),
            pairing_work_by_id: numbered(&self.pairing_work_by_id),
            take_pairing_work: numbered(&self.take_pairing_work),
            drop_pairing_work: numbered(&self.drop_pairing_work),
            withdraw_pairing_work: numbered(&self.withdraw_pairing_work),
            close_open_matches: numbered(&self.close_open_matches),
            interrupt_trainings: numbered(&self.interrupt_trainings),
            rename_policy: numbered(&self.rename_policy),
            insert_token: numbered(&self.insert_token),
            token_by_hash: numbered(&self.token_by_hash),
        }
    }
}
