"""Messages between the ``bakery`` command and its worker: length-prefixed JSON frames on a
Unix stream socket, the first of a request carrying the command's standard streams (file
descriptors, ``SCM_RIGHTS``).

A connection carries one request. The client sends one frame: ``{"op": "run", ...}``,
``{"op": "status"}`` or ``{"op": "stop"}``. For ``run`` the worker answers
``{"accepted": true}`` (or ``{"accepted": false, "reason": ...}``), then
``{"pid": N}`` when the command starts in child N, then ``{"exit": code}`` when it ends.
Standard library only.
"""

from __future__ import annotations

import array
import json
import socket
import struct

_LENGTH = struct.Struct(">I")

#: The largest frame either side accepts (a request holds the environment: some kB).
MAX_FRAME = 8 << 20

#: The most file descriptors a request carries (stdin, stdout, stderr).
MAX_FDS = 3


class ProtocolError(Exception):
    """The other side sent something that is not a frame of this protocol, or went away."""


def send(sock: socket.socket, message: dict, fds: list[int] | tuple = ()) -> None:
    """Send ``message`` as one frame, with ``fds`` attached to its first byte."""
    data = json.dumps(message, separators=(",", ":")).encode()
    frame = _LENGTH.pack(len(data)) + data
    if fds:
        sent = sock.sendmsg([frame], [(socket.SOL_SOCKET, socket.SCM_RIGHTS,
                                       array.array("i", fds))])
        frame = frame[sent:]
    if frame:
        sock.sendall(frame)


class Reader:
    """Frames from one connection, in order; descriptors that arrived are kept in
    :attr:`fds` (the receiver owns them and must close them)."""

    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.buffer = b""
        self.fds: list[int] = []

    def _fill(self) -> bool:
        space = socket.CMSG_SPACE(MAX_FDS * array.array("i").itemsize)
        data, ancillary, _flags, _addr = self.sock.recvmsg(65536, space)
        for level, kind, payload in ancillary:
            if level == socket.SOL_SOCKET and kind == socket.SCM_RIGHTS:
                fds = array.array("i")
                fds.frombytes(payload[:len(payload) - len(payload) % fds.itemsize])
                self.fds.extend(fds)
        self.buffer += data
        return bool(data)

    def next(self) -> dict:
        """The next frame; :class:`ProtocolError` at the end of the connection or on a
        malformed frame. A socket timeout propagates as :class:`TimeoutError`."""
        while len(self.buffer) < _LENGTH.size:
            if not self._fill():
                raise ProtocolError("the connection closed")
        (size,) = _LENGTH.unpack_from(self.buffer)
        if size > MAX_FRAME:
            raise ProtocolError(f"a frame of {size} bytes")
        while len(self.buffer) < _LENGTH.size + size:
            if not self._fill():
                raise ProtocolError("the connection closed within a frame")
        data = self.buffer[_LENGTH.size:_LENGTH.size + size]
        self.buffer = self.buffer[_LENGTH.size + size:]
        try:
            message = json.loads(data)
        except ValueError as exc:
            raise ProtocolError(f"not JSON: {exc}") from None
        if not isinstance(message, dict):
            raise ProtocolError("a frame that is not an object")
        return message
