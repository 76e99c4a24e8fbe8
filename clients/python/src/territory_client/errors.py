"""The one exception type of both clients."""

from __future__ import annotations

import email.utils
import time
from typing import Optional

__all__ = ["TerritoryError", "HTTP_STATUS_OF_GRPC", "parse_retry_after"]

#: The HTTP status the REST API gives the same fault as a gRPC status code (by name). A
#: REST 422 (a request that breaks a rule its schema cannot state, such as an illegal
#: action) and a 413 are INVALID_ARGUMENT over gRPC, so they read as 400 here.
HTTP_STATUS_OF_GRPC = {
    "INVALID_ARGUMENT": 400,
    "UNAUTHENTICATED": 401,
    "PERMISSION_DENIED": 403,
    "NOT_FOUND": 404,
    "ALREADY_EXISTS": 409,
    "FAILED_PRECONDITION": 409,
    "RESOURCE_EXHAUSTED": 429,
    "UNAVAILABLE": 503,
    "INTERNAL": 500,
}


class TerritoryError(Exception):
    """A failed call, over either transport.

    Attributes:
        code: the server's stable error code, e.g. ``illegal_action``, ``wrong_token``,
            ``policy_not_found`` (the same over REST and gRPC). A fault that never reached
            the server has a client-side code: ``connection_failed``, ``protocol_error``,
            or the lowercase gRPC status name (``unavailable``, ``deadline_exceeded``).
        message: what went wrong and what to do about it.
        http_status: the HTTP status of a REST reply (None over gRPC).
        grpc_status: the gRPC status code name, e.g. ``INVALID_ARGUMENT`` (None over REST).
        transport: ``rest``, ``grpc`` or ``stream``.
        retry_after: for a limit the server reached (429 / RESOURCE_EXHAUSTED:
            ``too_many_matches``, ``too_many_streams``, ``training_queue_full``, ...): how
            long it asks the caller to wait before trying again, in seconds, from the
            reply's ``Retry-After`` header (gRPC: ``retry-after`` metadata). None when the
            server gave none.
        owner: for ``elsewhere`` (the resource lives on another replica of the server):
            the owning replica's id (``r_<hex>``), when the server named it. The clients
            follow such an answer themselves; this error is what is left when that did
            not settle it.
        location: for ``elsewhere``: where the resource lives, the REST ``Location``
            (a URL) or the owner's gRPC address (``host:port``).
    """

    def __init__(
        self,
        code: str,
        message: str,
        *,
        http_status: Optional[int] = None,
        grpc_status: Optional[str] = None,
        transport: str = "",
        retry_after: Optional[float] = None,
        owner: Optional[str] = None,
        location: Optional[str] = None,
    ) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.http_status = http_status
        self.grpc_status = grpc_status
        self.transport = transport
        self.retry_after = retry_after
        self.owner = owner
        self.location = location

    @property
    def status(self) -> Optional[int]:
        """The HTTP status of the fault: the reply's over REST, the REST equivalent over gRPC."""
        if self.http_status is not None:
            return self.http_status
        if self.grpc_status is not None:
            return HTTP_STATUS_OF_GRPC.get(self.grpc_status)
        return None

    def __repr__(self) -> str:
        where = self.http_status if self.http_status is not None else self.grpc_status
        return f"TerritoryError({self.code!r}, {self.message!r}, status={where!r})"

    def __reduce__(self):  # picklable, keyword arguments included
        return (
            _rebuild,
            (
                self.code,
                self.message,
                self.http_status,
                self.grpc_status,
                self.transport,
                self.retry_after,
                self.owner,
                self.location,
            ),
        )


def _rebuild(
    code,
    message,
    http_status,
    grpc_status,
    transport,
    retry_after=None,
    owner=None,
    location=None,
) -> TerritoryError:
    return TerritoryError(
        code,
        message,
        http_status=http_status,
        grpc_status=grpc_status,
        transport=transport,
        retry_after=retry_after,
        owner=owner,
        location=location,
    )


def parse_retry_after(value: Optional[str], now: Optional[float] = None) -> Optional[float]:
    """A ``Retry-After`` value in seconds: whole seconds (``"3"``) or an HTTP date,
    counted from ``now`` (Unix seconds; the clock when None). None for a missing or
    unreadable value; a date in the past is 0."""
    if value is None:
        return None
    text = value.strip()
    if text.isdigit() and text.isascii():
        return float(int(text))
    try:
        at = email.utils.parsedate_to_datetime(text)
    except (TypeError, ValueError, IndexError):
        return None
    if at is None or at.tzinfo is None:
        return None
    return max(0.0, at.timestamp() - (time.time() if now is None else now))
