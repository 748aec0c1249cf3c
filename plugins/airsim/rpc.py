"""A small blocking msgpack-rpc client (the protocol AirSim's rpclib server speaks).

Framing (msgpack-rpc spec): request ``[0, msgid, method, params]``, response
``[1, msgid, error, result]``, notification ``[2, method, params]``. Every call has a deadline;
a call that times out closes the connection, because a late answer would otherwise be read as
the answer to the next call.
"""
from __future__ import annotations

import itertools
import socket
import threading
import time
from typing import Any, Optional

import msgpack

REQUEST, RESPONSE, NOTIFY = 0, 1, 2
MAX_BUFFER = 512 * 1024 * 1024  # a 4K float depth image is ~50 MB; leave room


class RpcError(Exception):
    """Base of the client's errors; the message is one line."""


class RpcConnectionError(RpcError):
    """The server could not be reached or dropped the connection (refused, reset, closed)."""


class RpcTimeout(RpcError):
    """No answer within the deadline."""


class RpcProtocolError(RpcError):
    """The peer does not speak msgpack-rpc (a wrong port, another service)."""


class RpcRemoteError(RpcError):
    """The server answered with an error (unknown method, wrong argument count, bad argument, ...)."""

    def __init__(self, method: str, error: Any):
        self.method, self.error = method, error
        super().__init__(f"{method}: server error: {error_text(error)}")


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def error_text(error: Any) -> str:
    if isinstance(error, bytes):
        return error.decode("utf-8", "replace")
    if isinstance(error, (list, tuple)):
        return "; ".join(error_text(e) for e in error)
    return " ".join(str(error).split())


class MsgpackRpcClient:
    """One TCP connection to a msgpack-rpc server; `call` is serialised by a lock."""

    def __init__(self, host: str, port: int, timeout: float = 10.0, connect_timeout: float = 3.0):
        self.host, self.port = host, int(port)
        self.timeout, self.connect_timeout = float(timeout), float(connect_timeout)
        self._sock: Optional[socket.socket] = None
        self._unpacker: Optional[msgpack.Unpacker] = None
        self._packer = msgpack.Packer(use_bin_type=True)
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        return self._sock is not None

    def connect(self) -> None:
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except ConnectionRefusedError:
            raise RpcConnectionError(f"connection to {self.address} refused (nothing listens there)") from None
        except socket.timeout:
            raise RpcTimeout(f"no answer from {self.address} within {self.connect_timeout:g} s while connecting "
                             f"(host down or a firewall dropping the port?)") from None
        except OSError as exc:
            raise RpcConnectionError(f"cannot connect to {self.address}: {exc.strerror or exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        # strings as str; a raw string that is not UTF-8 (an image sent as str) survives via surrogateescape
        self._unpacker = msgpack.Unpacker(raw=False, unicode_errors="surrogateescape", max_buffer_size=MAX_BUFFER,
                                          strict_map_key=False)

    def close(self) -> None:
        sock, self._sock, self._unpacker = self._sock, None, None
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    def call(self, method: str, *params: Any, timeout: Optional[float] = None) -> Any:
        """Send one request and wait for its response; raises an RpcError subclass on failure."""
        with self._lock:
            if self._sock is None:
                self.connect()
            budget = self.timeout if timeout is None else float(timeout)
            deadline = time.monotonic() + budget
            msgid = next(self._ids) & 0xFFFFFFFF
            payload = self._packer.pack([REQUEST, msgid, method, list(params)])
            try:
                self._send(payload, deadline)
                return self._receive(method, msgid, deadline)
            except (msgpack.exceptions.UnpackException, ValueError):
                self.close()
                raise RpcProtocolError(f"{method}: {self.address} answered with bytes that are not msgpack "
                                       f"(is this AirSim's RPC port?)") from None
            except socket.timeout:
                self.close()
                raise RpcTimeout(f"{method}: no answer from {self.address} within {budget:g} s") from None
            except (ConnectionError, OSError) as exc:
                self.close()
                why = "reset" if isinstance(exc, ConnectionResetError) else (exc.strerror or str(exc) or type(exc).__name__)
                raise RpcConnectionError(f"{method}: connection to {self.address} lost ({why})") from None

    def _send(self, payload: bytes, deadline: float) -> None:
        assert self._sock is not None
        self._sock.settimeout(max(deadline - time.monotonic(), 1e-3))
        self._sock.sendall(payload)

    def _receive(self, method: str, msgid: int, deadline: float) -> Any:
        sock, unpacker = self._sock, self._unpacker
        assert sock is not None and unpacker is not None
        while True:
            for msg in unpacker:
                if not isinstance(msg, (list, tuple)) or not msg:
                    self.close()
                    raise RpcProtocolError(f"{method}: {self.address} answered {_short(msg)}, not a msgpack-rpc "
                                           f"message (is this AirSim's RPC port?)")
                if msg[0] == RESPONSE and len(msg) == 4 and msg[1] == msgid:
                    if msg[2] is not None:
                        raise RpcRemoteError(method, msg[2])
                    return msg[3]
                # notifications and stale responses are not ours: skip them
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise socket.timeout()
            sock.settimeout(remaining)
            chunk = sock.recv(1 << 20)
            if not chunk:
                self.close()
                raise RpcConnectionError(f"{method}: {self.address} closed the connection (simulator stopped or restarted?)")
            unpacker.feed(chunk)

    def __enter__(self) -> "MsgpackRpcClient":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
