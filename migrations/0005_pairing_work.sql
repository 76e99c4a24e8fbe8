-- In-process tournament pairings as work items that any server on the database claims.
--
-- A tournament's coordinator queues each pairing of two server-side entrants here; any
-- replica with a free pairing worker claims one (a lease of kind 'pairing' on its id),
-- plays it, and in one transaction deletes the row and stores the pairing with its match
-- and episodes. The delete is fenced by the claimer's lease, so a worker that lost its
-- lease stores nothing, and the pairing's primary key stores its result once. A row whose
-- worker died is claimed again when its lease expires.

CREATE TABLE pairing_work (
    id               TEXT    NOT NULL PRIMARY KEY,   -- '<tournament id>/<number, 5 digits>'
    tournament_id    TEXT    NOT NULL REFERENCES tournaments (id) ON DELETE CASCADE,
    number           INTEGER NOT NULL CHECK (number >= 0),
    defender         INTEGER NOT NULL,               -- entrant index
    invader          INTEGER NOT NULL,               -- entrant index
    defender_policy  TEXT    NOT NULL,               -- the policy id the defender plays
    invader_policy   TEXT    NOT NULL,
    created_at_ms    INTEGER NOT NULL
);
CREATE INDEX pairing_work_created ON pairing_work (created_at_ms, id);
CREATE INDEX pairing_work_tournament ON pairing_work (tournament_id);
