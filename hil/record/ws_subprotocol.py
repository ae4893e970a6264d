"""A TCP front for the Foxglove WebSocket server that also accepts the protocol's former name.

foxglove-sdk's server (0.30) accepts the subprotocols ``foxglove.sdk.v1`` and ``foxglove.sdk.v1.1``
only, and answers a client offering ``foxglove.websocket.v1`` - the same protocol under its
earlier name, which older Foxglove releases and PlotJuggler's client still offer - with HTTP 400.
The SDK has no setting for the names it accepts, so the bridge serves the public port through
this front: it reads each connection's HTTP upgrade request, and when the client offers only the
former name, asks the SDK for ``foxglove.sdk.v1`` instead and answers the client with the name
it offered. Every byte after the handshake is passed through unchanged; the SDK listens on an
ephemeral loopback port that only this front connects to.
"""

from __future__ import annotations

import re
import socket
import threading

LEGACY = "foxglove.websocket.v1"
CURRENT = "foxglove.sdk.v1"
MAX_HEADER = 16384
_PROTOCOL = re.compile(rb"^(sec-websocket-protocol:[ \t]*)([^\r\n]*)\r\n", re.I | re.M)


def _split(data: bytes) -> tuple[bytes, bytes]:
    """(the HTTP head with its blank line, the bytes after it: frames sent right after)."""
    end = data.index(b"\r\n\r\n") + 4
    return data[:end], data[end:]


def rewrite_request(data: bytes) -> tuple[bytes, bool]:
    """(the request for the SDK, whether the client offered the former name only)."""
    head, rest = _split(data)
    m = _PROTOCOL.search(head)
    if m is None:
        return data, False
    offered = [p.strip() for p in m.group(2).decode("latin-1").split(",")]
    if LEGACY not in offered or any(p.startswith(CURRENT) for p in offered):
        return data, False
    value = ", ".join(CURRENT if p == LEGACY else p for p in offered).encode("latin-1")
    return head[: m.start(2)] + value + head[m.end(2) :] + rest, True


def rewrite_response(data: bytes) -> bytes:
    """The SDK's answer with the subprotocol named as the client offered it."""
    head, rest = _split(data)
    return _PROTOCOL.sub(lambda m: m.group(1) + LEGACY.encode() + b"\r\n", head, count=1) + rest


class SubprotocolFront:
    """Listens on ``host:port`` and passes each connection to ``upstream_port`` on loopback,
    translating the subprotocol name in the handshake (module doc)."""

    def __init__(self, host: str, port: int, upstream_port: int) -> None:
        self._upstream = ("127.0.0.1", upstream_port)
        self._sock = socket.create_server((host, port), reuse_port=False)
        self._sock.settimeout(0.2)
        self.port = self._sock.getsockname()[1]
        self._stop = threading.Event()
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._accept, daemon=True, name="hil-ws-front")
        self._thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _addr = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(
                target=self._serve, args=(client,), daemon=True, name="hil-ws-conn"
            ).start()

    def _track(self, *socks: socket.socket) -> None:
        with self._lock:
            self._conns.update(socks)

    def _serve(self, client: socket.socket) -> None:
        upstream = None
        try:
            client.settimeout(10.0)
            head = _read_head(client)
            if head is None:
                return
            head, legacy = rewrite_request(head)
            upstream = socket.create_connection(self._upstream, timeout=10.0)
            self._track(client, upstream)
            upstream.sendall(head)
            answer = _read_head(upstream)
            if answer is None:
                return
            client.sendall(rewrite_response(answer) if legacy else answer)
            client.settimeout(None)
            upstream.settimeout(None)
            back = threading.Thread(
                target=_pipe, args=(upstream, client), daemon=True, name="hil-ws-pipe"
            )
            back.start()
            _pipe(client, upstream)
            back.join(timeout=1.0)
        except OSError:
            pass
        finally:
            for s in (client, upstream):
                if s is not None:
                    _close(s)
                    with self._lock:
                        self._conns.discard(s)

    def close(self) -> None:
        self._stop.set()
        _close(self._sock)
        with self._lock:
            conns = list(self._conns)
        for s in conns:
            _close(s)
        self._thread.join(timeout=1.0)


def _read_head(sock: socket.socket) -> bytes | None:
    """The HTTP head up to and with its blank line, and any bytes after it; None when the
    peer closes first or sends more than MAX_HEADER without one."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(4096)
        if not chunk or len(buf) + len(chunk) > MAX_HEADER:
            return None
        buf += chunk
    return buf


def _pipe(src: socket.socket, dst: socket.socket) -> None:
    try:
        while True:
            data = src.recv(65536)
            if not data:
                break
            dst.sendall(data)
    except OSError:
        pass
    finally:
        try:
            dst.shutdown(socket.SHUT_WR)
        except OSError:
            pass


def _close(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    try:
        sock.close()
    except OSError:
        pass
