"""A gRPC bidirectional stream over one HTTP/2 connection of its own, driven in the
caller's thread (the ``h2`` protocol library over a plain socket).

grpcio's synchronous API hands every streamed request to a thread of its own and every
response back through another: two thread wake-ups per move, which dominate a move's
time on a small machine. This engine writes a request and reads its answer in the
calling thread, with no other thread involved: the ``Play`` stream gets about two and a
half times the moves per second. It speaks only what a plaintext ``Play`` call needs:
one stream, gRPC length-prefixed messages, flow control, pings (answered by ``h2``),
trailers and GOAWAY.
"""

from __future__ import annotations

import socket
import struct
import time
from typing import Any, Callable, Optional
from urllib.parse import unquote

import h2.config
import h2.connection
import h2.events
import h2.exceptions

from .address import not_grpc_error
from .errors import TerritoryError, parse_retry_after

_STATUS_NAMES = {
    0: "OK",
    1: "CANCELLED",
    2: "UNKNOWN",
    3: "INVALID_ARGUMENT",
    4: "DEADLINE_EXCEEDED",
    5: "NOT_FOUND",
    6: "ALREADY_EXISTS",
    7: "PERMISSION_DENIED",
    8: "RESOURCE_EXHAUSTED",
    9: "FAILED_PRECONDITION",
    10: "ABORTED",
    11: "OUT_OF_RANGE",
    12: "UNIMPLEMENTED",
    13: "INTERNAL",
    14: "UNAVAILABLE",
    15: "DATA_LOSS",
    16: "UNAUTHENTICATED",
}
_PREFIX = struct.Struct(">BI")


def split_host_port(target: str) -> Optional[tuple[str, int]]:
    """``host:port`` or ``[v6]:port`` as a pair; None for any other kind of target."""
    if target.startswith("["):
        host, sep, rest = target[1:].partition("]")
        if not sep or not rest.startswith(":"):
            return None
        port = rest[1:]
    else:
        host, sep, port = target.rpartition(":")
        if not sep or ":" in host or "/" in host or not host:
            return None
    if not port.isdigit():
        return None
    return host, int(port)


class Ended(Exception):
    """The server finished the stream with OK."""


class H2Stream:
    """One gRPC call with a request stream and a response stream."""

    def __init__(
        self,
        host: str,
        port: int,
        path: str,
        parse: Callable[[bytes], Any],
        *,
        metadata: tuple[tuple[str, str], ...] = (),
        timeout: Optional[float] = None,
    ) -> None:
        self._parse = parse
        self._buf = bytearray()
        self._status: Optional[int] = None
        self._message = ""
        self._code: Optional[str] = None
        self._retry_after: Optional[str] = None
        # A replica that does not own the resource names the one that does.
        self._owner: Optional[str] = None
        self._owner_grpc: Optional[str] = None
        # The HTTP status of a reply that is not gRPC (e.g. 404 from a REST port).
        self._http_status: Optional[str] = None
        self._grpc_status_seen = False
        self._target = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        self._ended = False
        self._closed = False
        self._timeout = timeout
        #: When the connection last carried anything (time.monotonic()).
        self.last_io = time.monotonic()
        try:
            self._sock = socket.create_connection((host, port), timeout=timeout)
        except OSError as e:
            raise TerritoryError(
                "unavailable",
                f"cannot connect to {host}:{port}: {e}",
                grpc_status="UNAVAILABLE",
                transport="stream",
            ) from e
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._conn = h2.connection.H2Connection(
            h2.config.H2Configuration(client_side=True, header_encoding="utf-8")
        )
        self._conn.initiate_connection()
        # Room for the server to send without waiting for our window updates.
        self._conn.increment_flow_control_window(1 << 24)
        self._sid = self._conn.get_next_available_stream_id()
        authority = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        headers = [
            (":method", "POST"),
            (":scheme", "http"),
            (":path", path),
            (":authority", authority),
            ("content-type", "application/grpc"),
            ("te", "trailers"),
            ("user-agent", "territory-client-python"),
            *metadata,
        ]
        self._conn.send_headers(self._sid, headers)
        self._flush()

    # ----- sending -----

    def _flush(self) -> None:
        out = self._conn.data_to_send()
        if out:
            try:
                self._sock.sendall(out)
            except OSError as e:
                self._fail_transport(e)

    def send(self, data: bytes) -> None:
        """Sends one serialised message (:class:`Ended` when the server has finished
        the stream already)."""
        if self._ended:
            raise Ended()  # the server finished the stream; what it sent last is unread
        frame = _PREFIX.pack(0, len(data)) + data
        while self._conn.local_flow_control_window(self._sid) < len(frame):
            self._receive()  # wait for the server's window update
        try:
            self._conn.send_data(self._sid, frame)
        except h2.exceptions.ProtocolError as e:
            raise TerritoryError(
                "stream_ended", f"cannot send on the stream: {e}", transport="stream"
            ) from e
        self._flush()

    def finish(self) -> None:
        """Half-closes the request stream."""
        if self._closed or self._ended:
            return
        try:
            self._conn.end_stream(self._sid)
            self._flush()
        except (h2.exceptions.ProtocolError, TerritoryError):
            pass

    # ----- receiving -----

    def recv(self) -> Any:
        """The next message; :class:`Ended` when the server finished with OK; a
        :class:`TerritoryError` when it finished with another status."""
        while True:
            buf = self._buf
            if len(buf) >= 5:
                _, n = _PREFIX.unpack_from(buf)
                if len(buf) >= 5 + n:
                    data = bytes(buf[5 : 5 + n])
                    del buf[: 5 + n]
                    return self._parse(data)
            if self._ended:
                self._raise_status()
            self._receive()

    def _receive(self) -> None:
        try:
            data = self._sock.recv(1 << 16)
        except socket.timeout as e:
            raise TerritoryError(
                "deadline_exceeded",
                "no answer on the Play stream in time",
                grpc_status="DEADLINE_EXCEEDED",
                transport="stream",
            ) from e
        except OSError as e:
            self._fail_transport(e)
        if not data:
            self._fail_transport(ConnectionError("the server closed the connection"))
        self._process(data)

    def poll(self) -> bool:
        """Handles what the server sent meanwhile without waiting (answers its pings);
        False when the stream or its connection is gone."""
        if self._closed or self._ended:
            return False
        try:
            self._sock.setblocking(False)
            while True:
                try:
                    data = self._sock.recv(1 << 16)
                except (BlockingIOError, InterruptedError):
                    break
                if not data:
                    self._ended = True
                    break
                self._process(data)
        except (OSError, TerritoryError):
            self._ended = True
        finally:
            if not self._closed:
                try:
                    self._sock.settimeout(self._timeout)
                except OSError:
                    self._ended = True
        if self._ended:
            self.close()
        self.last_io = time.monotonic()
        return not self._ended

    def _process(self, data: bytes) -> None:
        self.last_io = time.monotonic()
        try:
            events = self._conn.receive_data(data)
        except h2.exceptions.ProtocolError as e:
            raise TerritoryError("protocol_error", f"HTTP/2: {e}", transport="stream") from e
        for ev in events:
            if isinstance(ev, h2.events.DataReceived):
                self._buf += ev.data
                if ev.flow_controlled_length:
                    self._conn.acknowledge_received_data(ev.flow_controlled_length, ev.stream_id)
            elif isinstance(ev, (h2.events.ResponseReceived, h2.events.TrailersReceived)):
                self._headers(ev.headers)
            elif isinstance(ev, h2.events.StreamEnded):
                self._ended = True
            elif isinstance(ev, h2.events.StreamReset):
                self._ended = True
                if self._status is None:
                    self._status, self._message = (
                        1,
                        f"the server reset the stream (error code {ev.error_code})",
                    )
            elif isinstance(ev, h2.events.ConnectionTerminated):
                self._ended = True
                if self._status is None:
                    self._status, self._message = 14, "the server closed the connection (GOAWAY)"
        self._flush()

    def _headers(self, headers: Any) -> None:
        for name, value in headers:
            if name == ":status" and value != "200":
                self._http_status = value
                self._status, self._message = (
                    14 if value in ("502", "503", "504") else 2,
                    f"HTTP status {value}",
                )
            elif name == "grpc-status":
                self._grpc_status_seen = True
                self._status = int(value)
            elif name == "grpc-message":
                self._message = unquote(value)
            elif name == "x-error-code":
                self._code = value
            elif name == "retry-after":
                self._retry_after = value
            elif name == "x-territory-owner":
                self._owner = value
            elif name == "x-territory-owner-grpc":
                self._owner_grpc = value

    def _raise_status(self) -> None:
        status = 0 if self._status is None else self._status
        if status == 0:
            raise Ended()
        if self._http_status is not None and not self._grpc_status_seen:
            raise not_grpc_error(self._target, self._http_status, "stream")
        name = _STATUS_NAMES.get(status, "UNKNOWN")
        message = self._message
        code = self._code
        head, sep, rest = message.partition(": ")
        if (
            sep
            and (code is None or head == code)
            and head.replace("_", "").isalnum()
            and head.islower()
        ):
            code, message = head, rest
        raise TerritoryError(
            code or name.lower(),
            message,
            grpc_status=name,
            transport="stream",
            retry_after=parse_retry_after(self._retry_after),
            owner=self._owner,
            location=self._owner_grpc,
        )

    def _fail_transport(self, e: BaseException) -> None:
        self._ended = True
        self.close()
        raise TerritoryError(
            "unavailable",
            f"the Play stream's connection failed: {e}",
            grpc_status="UNAVAILABLE",
            transport="stream",
        ) from e

    # ----- lifetime -----

    def cancel(self) -> None:
        """Resets the stream and closes the connection."""
        if self._closed:
            return
        try:
            if not self._ended:
                self._conn.reset_stream(self._sid, error_code=8)  # CANCEL
            self._conn.close_connection()
            self._sock.sendall(self._conn.data_to_send())
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
        self.close()

    def drain(self) -> None:
        """Reads to the end of the stream (after :meth:`finish`), then closes."""
        try:
            while True:
                self.recv()
        except (Ended, TerritoryError):
            pass
        self.close()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._sock.close()
            except OSError:
                pass
