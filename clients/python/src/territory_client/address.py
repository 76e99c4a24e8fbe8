"""Server addresses: one rule for every client, environment and example.

- **gRPC** is addressed as ``host:port`` (``[::1]:50051`` for IPv6). A gRPC client also
  takes ``grpc://host:port`` and ``http://host:port`` (the same plaintext port), and
  grpcio's own target forms (``dns:``, ``unix:``, ``ipv4:``, ``ipv6:``).
- **REST** is addressed as ``http://host:port`` (or ``https://``, with an optional path
  prefix). A REST client also takes ``host:port``, read as ``http://host:port``.
- Where the transport is chosen from the address (:func:`transport_of`: the examples,
  :func:`territory_client.connect` without a transport), ``http://`` and ``https://`` mean
  REST and anything else means gRPC.

Anything else is refused with an :class:`AddressError` whose message names the form to
give. A client pointed at the other transport's port is told so on its first call (see
:func:`not_grpc_error` and :func:`not_rest_error`).
"""

from __future__ import annotations

import socket
from typing import Optional
from urllib.parse import urlsplit

from .errors import TerritoryError

__all__ = [
    "AddressError",
    "DEFAULT_GRPC",
    "DEFAULT_REST",
    "grpc_address",
    "not_grpc_error",
    "not_rest_error",
    "rest_url",
    "transport_of",
]

#: ``territory serve``'s default gRPC address.
DEFAULT_GRPC = "127.0.0.1:50051"
#: ``territory serve``'s default REST address.
DEFAULT_REST = "http://127.0.0.1:8080"

# grpcio's name-resolver schemes, passed through as they are.
_GRPC_SCHEMES = ("dns:", "unix:", "unix-abstract:", "ipv4:", "ipv6:", "vsock:")


class AddressError(TerritoryError, ValueError):
    """An address that is not of the form its transport takes (code ``invalid_address``).

    A :class:`~territory_client.TerritoryError` and a :class:`ValueError`."""

    def __init__(self, message: str, transport: str) -> None:
        super().__init__("invalid_address", message, transport=transport)


def _host_port(text: str) -> Optional[tuple[str, int]]:
    """``host:port`` or ``[v6]:port`` as a pair (None when it is neither)."""
    if text.startswith("["):
        host, sep, rest = text[1:].partition("]")
        if not sep or not rest.startswith(":"):
            return None
        port = rest[1:]
    else:
        host, sep, port = text.rpartition(":")
        if not sep or ":" in host or "/" in host:
            return None
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        return None
    return host, int(port)


def transport_of(address: Optional[str]) -> str:
    """The transport an address names: ``"rest"`` for ``http(s)://...``, else ``"grpc"``."""
    if address is not None and address.lower().startswith(("http://", "https://")):
        return "rest"
    return "grpc"


def grpc_address(address: str) -> str:
    """The gRPC target of ``address``: ``host:port`` from ``host:port``,
    ``grpc://host:port`` or ``http://host:port``; grpcio's own target forms unchanged.
    Raises :class:`AddressError` for anything else."""
    text = address.strip()
    lower = text.lower()
    if lower.startswith(_GRPC_SCHEMES):
        return text
    if lower.startswith("https://"):
        raise AddressError(
            f"{address!r}: the server's gRPC port is plaintext (no TLS); give host:port, "
            f"e.g. {DEFAULT_GRPC}",
            "grpc",
        )
    for prefix in ("grpc://", "http://"):
        if lower.startswith(prefix):
            rest = text[len(prefix) :].rstrip("/")
            if _host_port(rest) is not None:
                return rest
            raise AddressError(
                f"{address!r} is not a gRPC address: give host:port, e.g. {DEFAULT_GRPC} "
                "(no path after the port)",
                "grpc",
            )
    if "://" in text:
        scheme = text.split("://", 1)[0]
        raise AddressError(
            f"{address!r}: a gRPC address is host:port (e.g. {DEFAULT_GRPC}), "
            f"not a {scheme}:// URL",
            "grpc",
        )
    if _host_port(text) is None:
        raise AddressError(
            f"{address!r} is not a gRPC address: give host:port, e.g. {DEFAULT_GRPC}",
            "grpc",
        )
    return text


def rest_url(address: str) -> str:
    """The REST base URL of ``address``: ``http(s)://host[:port][/prefix]`` without a
    trailing slash, or ``http://host:port`` from ``host:port``. Raises
    :class:`AddressError` for anything else."""
    text = address.strip()
    if "://" not in text:
        if _host_port(text) is None:
            raise AddressError(
                f"{address!r} is not a REST address: give http://host:port, e.g. {DEFAULT_REST}",
                "rest",
            )
        return f"http://{text}"
    scheme = text.split("://", 1)[0].lower()
    if scheme == "grpc":
        raise AddressError(
            f"{address!r} is a gRPC address; the REST API takes http://host:port "
            f"(e.g. {DEFAULT_REST}), or use GrpcClient for gRPC",
            "rest",
        )
    if scheme not in ("http", "https"):
        raise AddressError(
            f"{address!r}: a REST address is http://host:port or https://host:port "
            f"(e.g. {DEFAULT_REST})",
            "rest",
        )
    try:
        parts = urlsplit(text)
        parts.port  # noqa: B018 - raises ValueError for a port that is not a number
    except ValueError as e:
        raise AddressError(
            f"{address!r} is not a REST address ({e}): give http://host:port, e.g. {DEFAULT_REST}",
            "rest",
        ) from None
    if not parts.hostname or parts.query or parts.fragment:
        raise AddressError(
            f"{address!r} is not a REST address: give http://host:port, e.g. {DEFAULT_REST}",
            "rest",
        )
    return f"{parts.scheme.lower()}://{parts.netloc}{parts.path.rstrip('/')}"


def not_grpc_error(
    target: str, http_status: Optional[object], transport: str = "grpc"
) -> TerritoryError:
    """The error of a gRPC call that an HTTP server answered as plain HTTP (``wrong_port``):
    the port is the REST API's, most likely."""
    answer = f"with HTTP status {http_status}" if http_status is not None else "as plain HTTP"
    return TerritoryError(
        "wrong_port",
        f"{target} answered the gRPC call {answer}, not gRPC: this looks "
        "like the REST port; gRPC is on the server's other port (`territory serve --grpc`, "
        f"{DEFAULT_GRPC} by default). For the REST API, use RestClient('http://{target}').",
        grpc_status="UNIMPLEMENTED",
        transport=transport,
    )


#: A request body of more than this many bytes may be refused by the server before it has
#: read it all (its limit is 64 KiB, 16 MiB for a policy upload).
BODY_LIMIT = 65536


def not_rest_error(
    url: str, host: str, port: int, cause: BaseException, body_size: int = 0
) -> TerritoryError:
    """The error of a REST request whose connection failed: ``wrong_port`` when the port
    speaks only HTTP/2 (the gRPC port, most likely), else ``connection_failed``; that one
    says that the body may be past the server's limit when the connection failed while a
    body of more than :data:`BODY_LIMIT` bytes was sent (the server answers such a body
    413 ``body_too_large`` and closes the connection without reading the rest: the
    client reports that answer where it could still read it)."""
    if speaks_only_http2(host, port):
        return TerritoryError(
            "wrong_port",
            f"{url} does not speak HTTP/1.1 but answers HTTP/2: this looks like the gRPC port; "
            f"the REST API is on the server's other port (`territory serve --http`, "
            f"{DEFAULT_REST} by default). For gRPC, use GrpcClient('{host}:{port}').",
            transport="rest",
        )
    if body_size > BODY_LIMIT:
        return TerritoryError(
            "connection_failed",
            f"{url}: the server closed the connection before it read the request's body "
            f"({body_size} bytes; {cause}): the body is most likely too large for the "
            f"server, which takes at most {BODY_LIMIT} bytes (16777216 for a policy "
            "upload) and answers a larger one 413 body_too_large",
            transport="rest",
        )
    return TerritoryError("connection_failed", f"{url}: {cause}", transport="rest")


def speaks_http1(host: str, port: int, timeout: float = 2.0) -> bool:
    """Whether ``host:port`` answers an HTTP/1.1 request (a probe, made only after a
    gRPC call there failed in a way a gRPC server does not fail)."""
    authority = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    request = f"GET /healthz HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n"
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.sendall(request.encode())
            head = b""
            while len(head) < 7:
                chunk = sock.recv(7 - len(head))
                if not chunk:
                    break
                head += chunk
    except OSError:
        return False
    return head == b"HTTP/1."


# The HTTP/2 client preface and an empty SETTINGS frame.
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def speaks_only_http2(host: str, port: int, timeout: float = 2.0) -> bool:
    """Whether ``host:port`` answers the HTTP/2 preface with a SETTINGS frame and does not
    answer an HTTP/1.1 request (probes, made only after an HTTP/1.1 request there failed:
    the REST port speaks both, so a REST request that failed there for another reason, a
    body the server stopped reading, is not taken for one sent to the gRPC port)."""
    return _answers_http2(host, port, timeout) and not speaks_http1(host, port, timeout)


def _answers_http2(host: str, port: int, timeout: float) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.sendall(_H2_PREFACE)
            head = b""
            while len(head) < 9:
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    return False
                head += chunk
    except OSError:
        return False
    return head[3] == 0x04  # the frame type of SETTINGS


def refused_advice(transport: str) -> str:
    """What to do when nothing listens at a client's address (connection refused): start
    a server, or give the address of a running one; which port is which."""
    form = "http://host:port of its REST port" if transport == "rest" else "host:port of its gRPC port"
    return (
        "; nothing is listening there: start the server (`territory serve`, or "
        "`cargo run --release -- serve` from the repository), which listens on "
        f"{DEFAULT_REST} for REST and {DEFAULT_GRPC} for gRPC, or pass the address of a "
        f"running server ({form})"
    )


def is_refused(e: object) -> bool:
    """Whether an error says the connection was refused (no server at the address)."""
    if isinstance(e, ConnectionRefusedError):
        return True
    text = str(e)
    return "Connection refused" in text or "ECONNREFUSED" in text
