-- As migrations/0004_replicas.sql, in PostgreSQL's types. Several servers on one database:
-- the deployment this back end is for.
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
    started_at_ms  BIGINT  NOT NULL
);

CREATE TABLE leases (
    kind      TEXT    NOT NULL,         -- replica | training | tournament | batch
    id        TEXT    NOT NULL,
    owner     TEXT    NOT NULL,         -- a replica id
    until_ms  BIGINT  NOT NULL,
    PRIMARY KEY (kind, id)
);
CREATE INDEX leases_owner ON leases (owner);
