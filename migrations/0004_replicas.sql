-- Several servers on one database (the PostgreSQL deployment; a SQLite file has one server,
-- which uses the same tables alone).
--
-- A replica is one `territory serve` process and the addresses it advertises. A lease is
-- one process's hold on something for a while: its own liveness (kind 'replica'), a
-- training or a tournament it runs (kinds 'training', 'tournament'), a batch it keeps in
-- memory ('batch'). A lease whose `until_ms` has passed is free to take. An open match
-- names the replica that holds it in memory (`owner`); once that replica's lease has
-- expired, another marks the match interrupted.

ALTER TABLE matches ADD COLUMN owner TEXT;
CREATE INDEX matches_open_owner ON matches (owner) WHERE status = 'open';

CREATE TABLE replicas (
    id             TEXT    NOT NULL PRIMARY KEY,
    http           TEXT,                -- the advertised REST base URL
    grpc           TEXT,                -- the advertised gRPC address (host:port)
    started_at_ms  INTEGER NOT NULL
) WITHOUT ROWID;

CREATE TABLE leases (
    kind      TEXT    NOT NULL,         -- replica | training | tournament | batch
    id        TEXT    NOT NULL,
    owner     TEXT    NOT NULL,         -- a replica id
    until_ms  INTEGER NOT NULL,
    PRIMARY KEY (kind, id)
) WITHOUT ROWID;
CREATE INDEX leases_owner ON leases (owner);
