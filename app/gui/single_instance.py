"""One RollerPath per user: a second launch hands its files to the running one and ends.

The first instance listens on a local socket (a named pipe on Windows, a socket file on Linux)
whose name is derived from the user's data folder, so two users on one computer, and tests with
their own `ROLLERPATH_HOME`, each have their own. A second launch connects, sends one JSON line
`{"open": [paths]}`, waits for the reply `ok` and exits; the first opens the paths in the right
forms and brings its window to the front. If the socket is left over from a crashed instance
nothing answers, and the new launch takes the name over.
"""

from __future__ import annotations

import hashlib
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from PySide6.QtCore import QObject, Signal
from PySide6.QtNetwork import QLocalServer, QLocalSocket

from app.core import paths as app_paths

log = logging.getLogger(__name__)

CONNECT_MS = 2000
REPLY_MS = 30000  # a first instance busy with a job may take a while to answer


def server_name() -> str:
    folder = str(app_paths.user_data_dir().resolve()).lower()
    digest = hashlib.sha1(folder.encode("utf-8")).hexdigest()[:12]
    return f"RollerPath-{digest}"


def hand_over(paths: Sequence[str | Path], name: str | None = None) -> bool:
    """Give `paths` to a running instance; False when none is listening (we are the first).

    Once connected the files are handed over even if the answer is slow: a running instance
    exists, and a second one must not start beside it.
    """
    socket = QLocalSocket()
    socket.connectToServer(name or server_name())
    if not socket.waitForConnected(CONNECT_MS):
        return False
    _allow_foreground()
    message = json.dumps({"open": [str(Path(p).resolve()) for p in paths]}) + "\n"
    socket.write(message.encode("utf-8"))
    socket.waitForBytesWritten(REPLY_MS)
    answered = socket.waitForReadyRead(REPLY_MS)
    reply = bytes(socket.readAll().data()).decode("utf-8", "replace").strip() if answered else ""
    if reply != "ok":
        log.warning("single instance: the running RollerPath answered %r", reply or "nothing")
    socket.disconnectFromServer()
    return True


def _allow_foreground() -> None:
    """On Windows only the program the user just started may bring a window to the front; the
    second launch passes that right on, or the first one's window would only flash."""
    if sys.platform != "win32":
        return
    try:
        import ctypes

        ctypes.windll.user32.AllowSetForegroundWindow(-1)  # ASFW_ANY
    except (AttributeError, OSError):
        pass


class InstanceServer(QObject):
    """Listens for later launches; `received(paths)` for each hand-over."""

    received = Signal(list)

    def __init__(self, handler: Callable[[list[str]], None] | None = None, name: str | None = None):
        super().__init__()
        self.name = name or server_name()
        self.server = QLocalServer(self)
        self.server.setSocketOptions(QLocalServer.SocketOption.UserAccessOption)
        self.server.newConnection.connect(self._connection)
        if handler is not None:
            self.received.connect(handler)
        self._buffers: dict[QLocalSocket, bytes] = {}

    def listen(self) -> bool:
        if self.server.listen(self.name):
            log.info("single instance: listening on %s", self.name)
            return True
        # a socket file left by a crashed instance (Unix): nothing answered hand_over, so take it
        QLocalServer.removeServer(self.name)
        ok = self.server.listen(self.name)
        if ok:
            log.info("single instance: listening on %s (stale name removed)", self.name)
        else:
            log.warning(
                "single instance: cannot listen on %s: %s", self.name, self.server.errorString()
            )
        return ok

    def close(self) -> None:
        self.server.close()

    def _connection(self) -> None:
        while self.server.hasPendingConnections():
            socket = self.server.nextPendingConnection()
            self._buffers[socket] = b""
            socket.readyRead.connect(lambda s=socket: self._read(s))
            socket.disconnected.connect(lambda s=socket: self._buffers.pop(s, None))
            socket.disconnected.connect(socket.deleteLater)

    def _read(self, socket: QLocalSocket) -> None:
        data = self._buffers.get(socket, b"") + bytes(socket.readAll().data())
        if b"\n" not in data:
            self._buffers[socket] = data
            return
        line, _, rest = data.partition(b"\n")
        self._buffers[socket] = rest
        try:
            message = json.loads(line.decode("utf-8"))
            files = [str(p) for p in message.get("open", [])]
        except (ValueError, AttributeError, TypeError):
            log.warning("single instance: unreadable message %r", line[:200])
            socket.write(b"error\n")
            socket.flush()
            return
        socket.write(b"ok\n")
        socket.flush()
        log.info("single instance: handed over %s", files)
        self.received.emit(files)
