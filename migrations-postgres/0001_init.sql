-- Initial schema of the territory server store, PostgreSQL edition: the same tables,
-- columns and keys as migrations/0001_init.sql (SQLite), in PostgreSQL's types (BIGINT
-- for every integer, BOOLEAN for flags, DOUBLE PRECISION for reals). The two folders are
-- kept side by side and change together; a migration that ran must never change.

CREATE TABLE policies (
    id              TEXT             NOT NULL PRIMARY KEY,
    name            TEXT             NOT NULL,
    game            TEXT             NOT NULL,  -- preset name or "custom"
    role            TEXT             NOT NULL,  -- "invader" | "defender"
    algorithm       TEXT             NOT NULL,
    reference       BOOLEAN          NOT NULL,
    exploitability  DOUBLE PRECISION,
    hash            TEXT             NOT NULL,
    body            TEXT             NOT NULL,  -- territory-policy/v1 JSON, verbatim
    created_at_ms   BIGINT           NOT NULL
);
CREATE UNIQUE INDEX policies_name ON policies (name);
CREATE INDEX policies_created ON policies (created_at_ms, name);

CREATE TABLE trainings (
    id               TEXT    NOT NULL PRIMARY KEY,
    status           TEXT    NOT NULL,  -- queued | running | finished | failed | interrupted
    request          TEXT    NOT NULL,  -- JSON
    done             BIGINT  NOT NULL CHECK (done >= 0),
    total            BIGINT  NOT NULL CHECK (total >= 0),
    curve            TEXT,              -- JSON
    defender_policy  TEXT,              -- policy id (no foreign key: written in any order)
    invader_policy   TEXT,              -- policy id
    error            TEXT,
    created_at_ms    BIGINT  NOT NULL,
    updated_at_ms    BIGINT  NOT NULL
);
CREATE INDEX trainings_created ON trainings (created_at_ms, id);
CREATE INDEX trainings_status ON trainings (status);

CREATE TABLE matches (
    id             TEXT    NOT NULL PRIMARY KEY,
    status         TEXT    NOT NULL,    -- open | finished | closed | abandoned | interrupted | forfeited
    spec           TEXT    NOT NULL,    -- JSON, opaque
    summary        TEXT    NOT NULL,    -- JSON, opaque
    created_at_ms  BIGINT  NOT NULL,
    updated_at_ms  BIGINT  NOT NULL
);
CREATE INDEX matches_created ON matches (created_at_ms);
CREATE INDEX matches_status ON matches (status);

CREATE TABLE episodes (
    match_id       TEXT    NOT NULL REFERENCES matches (id) ON DELETE CASCADE,
    number         BIGINT  NOT NULL CHECK (number >= 0),
    outcome        TEXT    NOT NULL,    -- capture | invasion | truncated | abandoned
    distance       BIGINT  NOT NULL CHECK (distance >= 0),
    steps          BIGINT  NOT NULL CHECK (steps >= 0),
    moves          TEXT    NOT NULL,    -- the episode's moves, opaque
    created_at_ms  BIGINT  NOT NULL,
    PRIMARY KEY (match_id, number)
);
