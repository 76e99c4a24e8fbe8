"""Following a resource to the replica that owns it.

Several ``territory serve`` processes (replicas) may share one database. A match with
remote seats, a batch, or a tournament's coordination lives in the memory of one of them,
its owner; any other replica answers a request for it with the owner's address:

- REST: ``307 Temporary Redirect`` with ``Location:`` (the same path and query on the
  owner), ``x-territory-owner: r_<hex>`` and the error body of code ``elsewhere``;
- gRPC: status ``UNAVAILABLE``, message ``elsewhere: ...``, and the trailing metadata
  ``x-error-code: elsewhere``, ``x-territory-owner``, ``x-territory-owner-grpc``
  (``host:port``) and ``x-territory-owner-http``.

The clients follow these themselves (see the README's "Replicas" section). This module
holds what the four clients share: the hop limit, the owner table that makes a resource's
later requests go straight to its owner, and reading a ``Location``.
"""

from __future__ import annotations

import threading
from typing import Optional
from urllib.parse import urljoin, urlsplit

from .errors import TerritoryError

#: How many redirects one REST request follows before it fails with ``elsewhere``.
MAX_HOPS = 3
#: The REST statuses that are followed: both keep the method and the body.
REDIRECT_STATUSES = frozenset({307, 308})
#: The metadata (and REST header) naming the owning replica.
OWNER_HEADER = "x-territory-owner"
#: The trailing metadata holding the owner's gRPC address (``host:port``).
OWNER_GRPC = "x-territory-owner-grpc"

# The collections whose members live on one replica.
_OWNED = frozenset({"matches", "batches", "tournaments"})


def resource_of(path: str) -> Optional[str]:
    """The owned resource a REST path is about (``matches/m_1`` for
    ``/v1/matches/m_1/step``), or None (a collection, a preset, a policy...)."""
    parts = path.split("?", 1)[0].split("/", 4)
    if len(parts) >= 4 and parts[1] == "v1" and parts[2] in _OWNED and parts[3]:
        return f"{parts[2]}/{parts[3]}"
    return None


class Owners:
    """Where the resources a client was sent elsewhere for live: a resource key
    (``matches/m_1``) -> the owner's address (a REST base URL, or a gRPC ``host:port``).

    Filled when a redirect is followed; read before each request on a resource, so that
    only the first request on it pays the redirect. Bounded: past ``limit`` entries the
    oldest is forgotten (its next request is redirected again). Thread-safe."""

    def __init__(self, limit: int = 4096) -> None:
        self._limit = limit
        self._map: dict[str, str] = {}
        self._lock = threading.Lock()

    def __bool__(self) -> bool:
        return bool(self._map)

    def get(self, key: Optional[str]) -> Optional[str]:
        if key is None or not self._map:
            return None
        return self._map.get(key)

    def put(self, key: Optional[str], where: str) -> None:
        if key is None:
            return
        with self._lock:
            self._map.pop(key, None)
            self._map[key] = where
            while len(self._map) > self._limit:
                del self._map[next(iter(self._map))]

    def forget(self, key: Optional[str], where: Optional[str] = None) -> None:
        """Forgets a resource's owner (only if it is still ``where``, when given)."""
        if key is None:
            return
        with self._lock:
            if where is None or self._map.get(key) == where:
                self._map.pop(key, None)


def follow(base: str, path: str, location: str) -> tuple[str, str]:
    """Where a redirect sends a request that went to ``base + path``: the new base URL
    and the path to request there. When the ``Location`` is the same path (and query) on
    another server, the path stays and the base is the owner's (kept for the resource's
    later requests); otherwise the base is the Location's origin and the path its path."""
    url = urljoin(base + path, location.strip())
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise TerritoryError(
            "protocol_error",
            f"{base}{path}: redirected to {location!r}, which is not an http(s) URL",
            transport="rest",
        )
    origin = f"{parts.scheme}://{parts.netloc}"
    full = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    if full.endswith(path):
        return origin + full[: len(full) - len(path)], path
    return origin, full


def too_many_hops(
    what: str, status: int, location: str, owner: Optional[str], message: str
) -> TerritoryError:
    """The error of a REST request still redirected after :data:`MAX_HOPS` redirects."""
    detail = f": {message}" if message else ""
    return TerritoryError(
        "elsewhere",
        f"{what}: still redirected after {MAX_HOPS} redirects (the last to {location}, "
        f"owner {owner or 'not named'}); the replicas do not agree on where it lives{detail}",
        http_status=status,
        transport="rest",
        owner=owner,
        location=location,
    )
