-- Tournaments (as migrations/0002_tournaments.sql): the request, the prepared state and
-- every finished pairing with its result, a pairing written in the same transaction as
-- its match and episodes.

CREATE TABLE tournaments (
    id             TEXT    NOT NULL PRIMARY KEY,
    status         TEXT    NOT NULL,    -- pending | running | finished | cancelled | failed
    spec           TEXT    NOT NULL,    -- JSON: game, episodes, seed, entrants (token hashes only)
    state          TEXT,                -- JSON: what preparation produced
    error          TEXT,
    created_at_ms  BIGINT  NOT NULL,
    updated_at_ms  BIGINT  NOT NULL
);
CREATE INDEX tournaments_created ON tournaments (created_at_ms, id);
CREATE INDEX tournaments_status ON tournaments (status);

CREATE TABLE tournament_pairings (
    tournament_id  TEXT    NOT NULL REFERENCES tournaments (id) ON DELETE CASCADE,
    number         BIGINT  NOT NULL CHECK (number >= 0),
    defender       TEXT    NOT NULL,    -- entrant name
    invader        TEXT    NOT NULL,    -- entrant name
    match_id       TEXT,                -- the match holding its episodes (none when forfeited unplayed)
    result         TEXT    NOT NULL,    -- JSON, opaque
    created_at_ms  BIGINT  NOT NULL,
    PRIMARY KEY (tournament_id, number)
);
