-- Credentials the server issued, as SHA-256 hashes only (as migrations/0003_tokens.sql).

CREATE TABLE tokens (
    hash           TEXT    NOT NULL PRIMARY KEY,   -- hex SHA-256 of the token
    owner          TEXT    NOT NULL,               -- the match, batch or tournament id
    created_at_ms  BIGINT  NOT NULL
);
