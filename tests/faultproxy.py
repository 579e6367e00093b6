"""A fault-injecting HTTP proxy in front of an S3-compatible server, for the store tests.

Each request from the client is read whole, then, at seeded random points (or for every
request whose path matches ``target``), one fault is injected instead of a clean relay:

- ``slowdown``: a 503 SlowDown error, as S3 returns when throttling (the server never sees it);
- ``reset``: the connection reset (RST), before or after the server got the request;
- ``stall``: the server's response held back past the client's read timeout, then dropped;
- ``truncate``: the response cut short, half its bytes sent, then the connection closed.

One request per client connection (``Connection: close`` both ways), so a fault never
leaks into the next request.
"""

from __future__ import annotations

import random
import socket
import struct
import threading
import time

FAULTS = ("slowdown", "reset", "stall", "truncate")

SLOWDOWN = (b"<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Error><Code>SlowDown</Code>"
            b"<Message>Please reduce your request rate.</Message><RequestId>fault</RequestId></Error>")


def _read_head(sock) -> tuple[bytes, bytes] | None:
    buf = b""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(65536)
        if not chunk:
            return None
        buf += chunk
    head, rest = buf.split(b"\r\n\r\n", 1)
    return head, rest


def _headers(head: bytes) -> dict[str, str]:
    out = {}
    for line in head.split(b"\r\n")[1:]:
        k, _, v = line.decode("latin-1").partition(":")
        out[k.strip().lower()] = v.strip()
    return out


def _read_body(sock, headers: dict, rest: bytes, no_body: bool = False, request: bool = False) -> bytes:
    """The message body after its head: by Content-Length, chunked, or (a response) to the
    end of the stream; a request with neither has none."""
    if no_body:
        return b""
    if "content-length" in headers:
        n = int(headers["content-length"])
        while len(rest) < n:
            chunk = sock.recv(65536)
            if not chunk:
                break
            rest += chunk
        return rest[:n]
    if "chunked" in headers.get("transfer-encoding", "").lower():
        while not rest.endswith(b"0\r\n\r\n"):   # the last chunk (no trailers)
            chunk = sock.recv(65536)
            if not chunk:
                break
            rest += chunk
        return rest
    if request:
        return b""
    while chunk := sock.recv(65536):
        rest += chunk
    return rest


def _with_close(head: bytes) -> bytes:
    lines = [ln for ln in head.split(b"\r\n") if not ln.lower().startswith((b"connection:", b"keep-alive:"))]
    return b"\r\n".join(lines + [b"Connection: close"])


def _reset(sock) -> None:
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    sock.close()


class FaultProxy:
    """``FaultProxy(upstream_url, faults=("stall",), rate=0.3, seed=0)``; ``url`` is where
    clients connect. ``target``: a substring of the request line; matching requests always
    fail (``rate`` is then for the rest). ``injected`` counts the faults by kind."""

    def __init__(self, upstream: str, faults=FAULTS, rate: float = 0.25, seed: int = 0, stall_s: float = 3.0,
                 target: str | None = None):
        host, port = upstream.split("://", 1)[-1].rsplit(":", 1)
        self.upstream = (host, int(port))
        self.faults, self.rate, self.stall_s, self.target = tuple(faults), rate, stall_s, target
        self.rng, self.lock = random.Random(seed), threading.Lock()
        self.injected = {f: 0 for f in FAULTS}
        self.requests = 0
        self.server = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.server.getsockname()[1]}"
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.running = True
        self.thread.start()

    def close(self) -> None:
        self.running = False
        self.server.close()

    def _serve(self) -> None:
        while self.running:
            try:
                client, _ = self.server.accept()
            except OSError:
                return
            threading.Thread(target=self._handle, args=(client,), daemon=True).start()

    def _choose(self, request_line: bytes) -> str | None:
        with self.lock:
            self.requests += 1
            hit = self.target is not None and self.target.encode() in request_line
            fault = self.rng.choice(self.faults) if hit or self.rng.random() < self.rate else None
            if fault:
                self.injected[fault] += 1
            return fault

    def _handle(self, client) -> None:
        try:
            got = _read_head(client)
            if got is None:
                client.close()
                return
            head, rest = got
            headers = _headers(head)
            if headers.get("expect", "").lower() == "100-continue":   # botocore's, for large PUTs
                client.sendall(b"HTTP/1.1 100 Continue\r\n\r\n")
                head = b"\r\n".join(ln for ln in head.split(b"\r\n") if not ln.lower().startswith(b"expect:"))
            body = _read_body(client, headers, rest, request=True)
            line = head.split(b"\r\n", 1)[0]
            fault = self._choose(line)
            head_only = line.startswith(b"HEAD ")
            if fault == "slowdown":   # (a HEAD's answer has no body)
                client.sendall(b"HTTP/1.1 503 Slow Down\r\nContent-Type: application/xml\r\n"
                               b"Content-Length: %d\r\nConnection: close\r\n\r\n" % len(SLOWDOWN) +
                               (b"" if head_only else SLOWDOWN))
                client.close()
                return
            if fault == "reset" and self.rng.random() < 0.5:
                _reset(client)   # the request lost on the way
                return
            response = self._relay(_with_close(head) + b"\r\n\r\n" + body, head_only)
            if fault == "reset":
                _reset(client)   # the server did it, the answer is lost
            elif fault == "stall":
                time.sleep(self.stall_s)
                _reset(client)
            elif fault == "truncate":
                client.sendall(response[:max(1, len(response) // 2)])
                client.close()
            else:
                client.sendall(response)
                client.close()
        except OSError:
            client.close()

    def _relay(self, request: bytes, head_only: bool) -> bytes:
        with socket.create_connection(self.upstream) as up:
            up.sendall(request)
            got = _read_head(up)
            if got is None:
                return b""
            head, rest = got
            body = _read_body(up, _headers(head), rest, no_body=head_only or b" 204 " in head.split(b"\r\n")[0])
            return _with_close(head) + b"\r\n\r\n" + body
