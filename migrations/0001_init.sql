-- Initial schema of the territory server store.
--
-- Conventions: booleans are INTEGER 0/1, counters INTEGER, instants INTEGER milliseconds
-- since the Unix epoch, JSON documents TEXT stored verbatim (opaque to the store).
-- Status columns carry no CHECK constraint on purpose: the lifecycle vocabulary belongs
-- to the use-case layer, and SQLite cannot alter a CHECK without rebuilding the table.
-- Later migrations (e.g. 0002_tournaments.sql) add tables; this one must never change.

CREATE TABLE policies (
    id              TEXT    NOT NULL PRIMARY KEY,
    name            TEXT    NOT NULL,
    game            TEXT    NOT NULL,          -- preset name or "custom"
    role            TEXT    NOT NULL,          -- "invader" | "defender"
    algorithm       TEXT    NOT NULL,
    reference       INTEGER NOT NULL CHECK (reference IN (0, 1)),
    exploitability  REAL,
    hash            TEXT    NOT NULL,
    body            TEXT    NOT NULL,          -- territory-policy/v1 JSON, verbatim
    created_at_ms   INTEGER NOT NULL
);
CREATE UNIQUE INDEX policies_name ON policies (name);
CREATE INDEX policies_created ON policies (created_at_ms, name);

CREATE TABLE trainings (
    id               TEXT    NOT NULL PRIMARY KEY,
    status           TEXT    NOT NULL,         -- queued | running | finished | failed | interrupted
    request          TEXT    NOT NULL,         -- JSON
    done             INTEGER NOT NULL CHECK (done >= 0),
    total            INTEGER NOT NULL CHECK (total >= 0),
    curve            TEXT,                     -- JSON
    defender_policy  TEXT,                     -- policy id (no foreign key: written in any order)
    invader_policy   TEXT,                     -- policy id
    error            TEXT,
    created_at_ms    INTEGER NOT NULL,
    updated_at_ms    INTEGER NOT NULL
);
CREATE INDEX trainings_created ON trainings (created_at_ms, id);
CREATE INDEX trainings_status ON trainings (status);

CREATE TABLE matches (
    id             TEXT    NOT NULL PRIMARY KEY,
    status         TEXT    NOT NULL,           -- open | finished | closed | abandoned | interrupted | forfeited
    spec           TEXT    NOT NULL,           -- JSON, opaque
    summary        TEXT    NOT NULL,           -- JSON, opaque
    created_at_ms  INTEGER NOT NULL,
    updated_at_ms  INTEGER NOT NULL
);
CREATE INDEX matches_created ON matches (created_at_ms);
CREATE INDEX matches_status ON matches (status);

CREATE TABLE episodes (
    match_id       TEXT    NOT NULL REFERENCES matches (id) ON DELETE CASCADE,
    number         INTEGER NOT NULL CHECK (number >= 0),
    outcome        TEXT    NOT NULL,           -- capture | invasion | truncated | abandoned
    distance       INTEGER NOT NULL CHECK (distance >= 0),
    steps          INTEGER NOT NULL CHECK (steps >= 0),
    moves          TEXT    NOT NULL,           -- JSON array of joint moves, opaque
    created_at_ms  INTEGER NOT NULL,
    PRIMARY KEY (match_id, number)
) WITHOUT ROWID;
