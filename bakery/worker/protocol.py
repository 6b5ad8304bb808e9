"""Messages between the ``bakery`` command and its worker: length-prefixed frames on a Unix
stream socket, the first of a request carrying the command's standard streams (file
descriptors, ``SCM_RIGHTS``).

A frame is a dict of plain values (str, int, float, bool, None, lists and dicts of them)
in :mod:`marshal`'s format: C code the interpreter already holds, so the client imports
nothing for it. Both ends are the same user (the worker checks the peer's credentials before
it reads a byte, and the socket's folder is the user's alone), so no frame comes from
anyone the process does not already trust.

A connection carries one request. The client sends one frame: ``{"op": "run", ...}``,
``{"op": "status"}`` or ``{"op": "stop"}``. For ``run`` the worker answers
``{"accepted": true}`` (or ``{"accepted": false, "reason": ...}``), then
``{"pid": N}`` when the command starts in child N, then ``{"exit": code}`` when it ends.
Standard library only.
"""

from __future__ import annotations

import _socket
import array
import marshal

_LENGTH_BYTES = 4

#: The largest frame either side accepts (a request holds the environment: some kB).
MAX_FRAME = 8 << 20

#: The most file descriptors a request carries (stdin, stdout, stderr).
MAX_FDS = 3


class ProtocolError(Exception):
    """The other side sent something that is not a frame of this protocol, or went away."""


def send(sock, message: dict, fds: list[int] | tuple = ()) -> None:
    """Send ``message`` as one frame on ``sock`` (a Unix stream socket), with ``fds``
    attached to its first byte."""
    data = marshal.dumps(message)
    frame = len(data).to_bytes(_LENGTH_BYTES, "big") + data
    if fds:
        sent = sock.sendmsg([frame], [(_socket.SOL_SOCKET, _socket.SCM_RIGHTS,
                                       array.array("i", fds))])
        frame = frame[sent:]
    if frame:
        sock.sendall(frame)


class Reader:
    """Frames from one connection, in order; descriptors that arrived are kept in
    :attr:`fds` (the receiver owns them and must close them)."""

    def __init__(self, sock):
        self.sock = sock
        self.buffer = b""
        self.fds: list[int] = []

    def _fill(self) -> bool:
        space = _socket.CMSG_SPACE(MAX_FDS * array.array("i").itemsize)
        data, ancillary, _flags, _addr = self.sock.recvmsg(65536, space)
        for level, kind, payload in ancillary:
            if level == _socket.SOL_SOCKET and kind == _socket.SCM_RIGHTS:
                fds = array.array("i")
                fds.frombytes(payload[:len(payload) - len(payload) % fds.itemsize])
                self.fds.extend(fds)
        self.buffer += data
        return bool(data)

    def next(self) -> dict:
        """The next frame; :class:`ProtocolError` at the end of the connection or on a
        malformed frame. A socket timeout propagates as :class:`TimeoutError`."""
        while len(self.buffer) < _LENGTH_BYTES:
            if not self._fill():
                raise ProtocolError("the connection closed")
        size = int.from_bytes(self.buffer[:_LENGTH_BYTES], "big")
        if size > MAX_FRAME:
            raise ProtocolError(f"a frame of {size} bytes")
        while len(self.buffer) < _LENGTH_BYTES + size:
            if not self._fill():
                raise ProtocolError("the connection closed within a frame")
        data = self.buffer[_LENGTH_BYTES:_LENGTH_BYTES + size]
        self.buffer = self.buffer[_LENGTH_BYTES + size:]
        try:
            message = marshal.loads(data)
        except (ValueError, EOFError, TypeError) as exc:
            raise ProtocolError(f"not a frame: {exc}") from None
        if not isinstance(message, dict):
            raise ProtocolError("a frame that is not an object")
        return message
