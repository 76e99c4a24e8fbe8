-- Credentials the server issued (seat tokens of remote match seats, tokens of remote
-- tournament entrants), as SHA-256 hashes only: enough to tell a token the server never
-- issued (401 invalid_token) from one issued for something else (403 wrong_token).

CREATE TABLE tokens (
    hash           TEXT    NOT NULL PRIMARY KEY,   -- hex SHA-256 of the token
    owner          TEXT    NOT NULL,               -- the match or tournament id
    created_at_ms  INTEGER NOT NULL
) WITHOUT ROWID;
