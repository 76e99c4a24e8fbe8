"""Riding through a tournament's takeover: what ``compete`` does when the replica that
coordinates the tournament dies.

The entrant's session (the REST long-poll for the next match, the gRPC ``Compete``
stream) lives on the coordinating replica; the other replicas send the client there
(see :mod:`territory_client._redirect`). When that replica dies, its leases run out and
another replica takes the tournament over from the stored pairings; the pairing whose
match was cut is played again as a new match. Meanwhile the session calls fail:

- a connection error (refused, reset) to the dead owner the client was sent to;
- ``503 tournament_resuming`` (gRPC: UNAVAILABLE, ``x-error-code: tournament_resuming``)
  with ``Retry-After``, from a live replica, between the lease's end and the takeover;
- ``shutting_down`` from a replica that is stopping.

``compete`` then forgets the owner it was sent to, waits a little (the server's
``Retry-After`` when it gives one) and asks the address it was given again, until its
``takeover_timeout`` (:data:`DEFAULT_TAKEOVER_TIMEOUT` seconds of failures in a row) runs
out; then it raises the last error. :class:`Takeover` holds that deadline.

Before the entrant's session has been joined once, a connection error at the address
given itself is raised at once (a wrong address fails fast); a connection error at an
owner the client was sent to, and ``tournament_resuming``, are ridden through from the
first call on.
"""

from __future__ import annotations

import time
from typing import Optional

from .errors import TerritoryError

#: How long, in seconds of failures in a row, ``compete`` keeps asking while the
#: tournament's coordinator is replaced, by default.
DEFAULT_TAKEOVER_TIMEOUT = 60.0

# The server says: the tournament is between coordinators, or this replica is stopping
# or starting. Asked again whatever came before.
_RESUMING = frozenset({"tournament_resuming", "shutting_down", "not_ready"})
# The connection is lost: the server (or a proxy's upstream) is gone.
_LOST = frozenset(
    {"connection_failed", "unavailable", "stream_ended", "http_502", "http_503", "http_504"}
)

# The attribute that marks an error of a replica the client was sent to (an owner), not
# of the address it was given.
_AT_OWNER = "_territory_at_owner"

# The pauses between tries after a connection error: doubled from the first to the last.
_FIRST_PAUSE, _LAST_PAUSE = 0.2, 2.0
# The longest Retry-After honoured as it is.
_MAX_RETRY_AFTER = 5.0


def at_owner(error: TerritoryError, where: str) -> TerritoryError:
    """Marks ``error`` as one of the owner ``where`` (a replica the client was sent to)."""
    setattr(error, _AT_OWNER, where)
    return error


def is_at_owner(error: TerritoryError) -> bool:
    """Whether ``error`` came from an owner the client was sent to (see :func:`at_owner`)."""
    return getattr(error, _AT_OWNER, None) is not None


def lost(error: TerritoryError) -> bool:
    """Whether ``error`` says that the connection to the server is lost, or that the
    server is being replaced: a session or a match it holds is cut."""
    return error.code in _LOST or error.code in _RESUMING


class Takeover:
    """The deadline of ``compete``'s tries while a tournament's coordinator is replaced.

    ``timeout``: seconds of failures in a row before the error is raised (0: raised at
    once, as the clients did before they rode through takeovers)."""

    def __init__(self, timeout: Optional[float]) -> None:
        if timeout is None:
            timeout = DEFAULT_TAKEOVER_TIMEOUT
        timeout = float(timeout)
        if not timeout >= 0:
            raise ValueError(f"takeover_timeout is a number of seconds >= 0, got {timeout!r}")
        self.timeout = timeout
        self._until: Optional[float] = None
        self._tries = 0

    @property
    def enabled(self) -> bool:
        return self.timeout > 0

    def answered(self) -> None:
        """A session call succeeded: the next failure starts a new deadline."""
        self._until = None
        self._tries = 0

    def pause(self, error: TerritoryError, joined: bool) -> Optional[float]:
        """How long to wait before the session call is made again after ``error``, or
        None when it is to be raised: not an error of a takeover, or the deadline has
        passed. ``joined``: whether the session has been joined before."""
        if not self.enabled:
            return None
        if error.code not in _RESUMING:
            if error.code not in _LOST or not (joined or is_at_owner(error)):
                return None
        now = time.monotonic()
        if self._until is None:
            self._until = now + self.timeout
        left = self._until - now
        if left <= 0:
            return None
        if error.retry_after is not None and error.retry_after > 0:
            wait = min(error.retry_after, _MAX_RETRY_AFTER)
        else:
            wait = min(_FIRST_PAUSE * (2 ** min(self._tries, 8)), _LAST_PAUSE)
        self._tries += 1
        return max(0.0, min(wait, left))


def cut_note(error: TerritoryError) -> str:
    """What a :class:`~territory_client.MatchPlayed` of a cut match says in ``errors``."""
    return f"cut: {error.code}: {error.message}"
