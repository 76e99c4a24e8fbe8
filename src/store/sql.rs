//! The statements of both back ends, built once from one description of each table. They
//! are written with SQLite's `?` placeholders; [`Statements::numbered`] gives PostgreSQL's
//! `$1, $2, ...` form of the same text. The SQL itself is the common subset of the two
//! (`INSERT ... ON CONFLICT ... DO UPDATE SET c = excluded.c`, `LIMIT`), so one text serves
//! both.

use std::sync::LazyLock;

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
pub(super) struct Statements {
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
}

pub(super) static SQL: LazyLock<Statements> = LazyLock::new(|| Statements {
    insert_policy: POLICIES.insert(),
    policy_by_id: POLICIES.select("WHERE id = ?"),
    policy_by_name: POLICIES.select("WHERE name = ?"),
    policies: POLICIES.select("ORDER BY created_at_ms, name"),
    upsert_training: TRAININGS.upsert(),
    training_by_id: TRAININGS.select("WHERE id = ?"),
    trainings: TRAININGS.select("ORDER BY created_at_ms, id"),
    upsert_match: MATCHES.upsert(),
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
        }
    }
}
