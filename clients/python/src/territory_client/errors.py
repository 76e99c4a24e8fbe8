"""The one exception type of both clients."""

from __future__ import annotations

import email.utils
import json
import time
from typing import Optional

__all__ = ["TerritoryError", "HTTP_STATUS_OF_GRPC", "parse_retry_after"]

#: The action names of a match step, in the order of the proto's ``Action`` values.
ACTION_NAMES = ("up", "down", "left", "right", "stay")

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
            ``too_many_matches``, ``too_many_streams``, ``too_many_solves``, ...): how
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


class ArgumentError(TerritoryError, TypeError):
    """An argument of the wrong type or shape, refused at the call before anything is sent
    (code ``invalid_argument``): the message names the call, the parameter and the shape
    it takes, e.g. ``create_match: defender is a str: "remote" or a server policy's id,
    name or label such as "minimax-q"; got a dict ({'policy': 'minimax-q'})``. Also a
    :class:`TypeError`."""

    def __init__(self, message: str, *, transport: str = "") -> None:
        super().__init__("invalid_argument", message, transport=transport)

    def __reduce__(self):
        return (ArgumentError, (self.message,), {"transport": self.transport})


SEAT_SHAPE = (
    "a str: \"remote\" (your agent, which gets a token) or a server policy's id, name or "
    "label such as \"minimax-q\""
)
POLICY_SHAPE = "a str: a server policy's id, name or label such as \"minimax-q\""
TOKEN_SHAPE = "a str: the seat's token (create_match's reply: match.tokens[role])"
MATCH_ID_SHAPE = "a str: the match's id (create_match's reply: match.id)"


def need_str(call: str, name: str, value: object, shape: str, transport: str = "") -> None:
    """Raises :class:`ArgumentError` unless ``value`` is a str (an empty one goes to the
    server, which says what it lacks: ``missing_token``, ``unknown_action``, ...)."""
    if isinstance(value, str):
        return
    if value is None:
        raise ArgumentError(f"{call}: {name} is missing (None): it is {shape}", transport=transport)
    shown = repr(value)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    raise ArgumentError(
        f"{call}: {name} is {shape}; got a {type(value).__name__} ({shown})",
        transport=transport,
    )


def unknown_action(action: object, transport: str) -> TerritoryError:
    """The ``unknown_action`` error of a match step's action that is no action name, as the
    server gives it: 400 over REST, INVALID_ARGUMENT over gRPC (and on a Play stream).

    A match step's action is a name (``up``, ``down``, ``left``, ``right``, ``stay``); an
    integer is an action index only in a batch step, whose batch lists its actions. So an
    integer, None or any other value that is not a str is refused before it is sent (the
    proto's ``Action`` enum would take 3 as ``ACTION_LEFT``), and so is a word that is no
    action over gRPC (the proto has no value for it), with REST's message."""
    if isinstance(action, str):
        message = f"unknown action {json.dumps(action)} (expected up, down, left, right or stay)"
    else:
        message = (
            f"unknown action {action!r}: an action is one of up, down, left, right or stay "
            "(integers are action indices in a batch only)"
        )
    if transport == "rest":
        return TerritoryError("unknown_action", message, http_status=400, transport=transport)
    return TerritoryError(
        "unknown_action", message, grpc_status="INVALID_ARGUMENT", transport=transport
    )


def check_action(action: object, transport: str) -> None:
    """Raises :func:`unknown_action` unless ``action`` is a str (a str that is no action
    goes to the REST server, which says so; gRPC's conversion refuses it)."""
    if not isinstance(action, str):
        raise unknown_action(action, transport)


def check_step(match_id: object, token: object, action: object, transport: str) -> None:
    """The arguments of ``step(match_id, token, action)``."""
    call = "step(match_id, token, action)"
    need_str(call, "match_id", match_id, MATCH_ID_SHAPE, transport)
    need_str(call, "token", token, TOKEN_SHAPE, transport)
    check_action(action, transport)


def check_seats(invader: object, defender: object, transport: str) -> None:
    """The seat arguments of ``create_match``."""
    need_str("create_match", "invader", invader, SEAT_SHAPE, transport)
    need_str("create_match", "defender", defender, SEAT_SHAPE, transport)


def check_opponent(call: str, opponent: object, transport: str) -> None:
    """A batch's ``opponent``: one policy, or a sequence of one a match."""
    if isinstance(opponent, str) or opponent is None:
        need_str(call, "opponent", opponent, POLICY_SHAPE + ", or a list of them, one a match", transport)
        return
    if not isinstance(opponent, (list, tuple)):
        need_str(call, "opponent", opponent, POLICY_SHAPE + ", or a list of them, one a match", transport)
    for i, o in enumerate(opponent):  # type: ignore[arg-type]
        need_str(call, f"opponent[{i}]", o, POLICY_SHAPE, transport)
