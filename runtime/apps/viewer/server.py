"""Rerun's web viewer and its gRPC server, served on loopback by the ``rerun`` binary that the wheel ships.

The Python SDK's own ``serve_grpc``/``serve_web_viewer`` listen on every interface (0.0.0.0) with no way to
choose; the ``rerun`` command line takes ``--bind``. So the viewer runs ``rerun --serve-web --bind HOST`` as a
child process and logs to it over gRPC: the data then never leaves loopback unless ``bind`` says so.

What must hold: :meth:`WebViewerServer.start` returns once both ports accept connections (a ``RuntimeError``
with the server's last output if it exits first or is not up within ``timeout``); a port already taken is a
:class:`~teleimpedance.runtime.apps.usage.UsageError` naming the option that sets it, found before anything
starts. :meth:`stop` ends the child (SIGTERM, then SIGKILL after 5 s) and is safe to call twice. The child
inherits this process's nice value, and gets SIGKILL when this process dies in any way (a supervisor's
SIGKILL included), so no server outlives its viewer.
"""

from __future__ import annotations

import importlib.util
import socket
import subprocess
import time
from collections import deque
from pathlib import Path
from threading import Thread
from urllib.parse import quote

from teleimpedance.runtime.apps.usage import UsageError

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876


def rerun_binary() -> Path:
    """The ``rerun`` executable of the installed ``rerun-sdk`` wheel (package ``rerun_cli``)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or not spec.submodule_search_locations:
        raise UsageError(
            "the viewer needs the viewer extra (Rerun): `make sync` installs it, "
            "or `pip install 'teleimpedance[viewer]'`"
        )
    path = Path(next(iter(spec.submodule_search_locations))) / "rerun"
    if not path.exists():
        raise UsageError(f"the rerun-sdk wheel has no rerun binary at {path}; reinstall it (`make sync`)")
    return path


def _die_with_parent() -> None:
    """In the child, before ``exec``: SIGKILL when the process that started it dies, however it dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``; elsewhere nothing). The viewer starts the server before any thread of its own,
    so running this between fork and exec is safe."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def port_free(host: str, port: int) -> bool:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


class WebViewerServer:
    """``rerun --serve-web`` on ``bind``: the web viewer on ``web_port``, the gRPC proxy on ``grpc_port``."""

    def __init__(
        self,
        *,
        bind: str = "127.0.0.1",
        web_port: int = DEFAULT_WEB_PORT,
        grpc_port: int = DEFAULT_GRPC_PORT,
        memory_limit: str = "512MiB",
    ) -> None:
        self.bind = bind
        self.web_port = web_port
        self.grpc_port = grpc_port
        self.memory_limit = memory_limit
        self.proc: subprocess.Popen | None = None
        self.output: deque[str] = deque(maxlen=40)
        self._reader: Thread | None = None

    @property
    def host(self) -> str:
        """Where a browser on this machine reaches the server (a wildcard bind is reached on loopback)."""
        return {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(self.bind, self.bind)

    def _url_host(self) -> str:
        return f"[{self.host}]" if ":" in self.host else self.host

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{self._url_host()}:{self.grpc_port}/proxy"

    @property
    def page_url(self) -> str:
        """The web viewer's page, connected to the gRPC server: what to open in a browser."""
        return f"http://{self._url_host()}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def check_ports(self) -> None:
        for port, option in ((self.web_port, "--web-port"), (self.grpc_port, "--grpc-port")):
            if not port_free(self.bind, port):
                raise UsageError(
                    f"port {port} on {self.bind} ({option}) is already in use: another viewer still running? "
                    f"Stop it (`ss -ltnp 'sport = :{port}'` names it) or pass {option} with a free port"
                )

    def start(self, timeout: float = 30.0) -> WebViewerServer:
        self.check_ports()
        argv = [
            str(rerun_binary()),
            "--serve-web",
            "--bind",
            self.bind,
            "--port",
            str(self.grpc_port),
            "--web-viewer-port",
            str(self.web_port),
            "--server-memory-limit",
            self.memory_limit,
            "--hide-welcome-screen",
        ]
        self.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
            preexec_fn=_die_with_parent,
        )
        self._reader = Thread(target=self._read, name="rerun server output", daemon=True)
        self._reader.start()
        end = time.monotonic() + timeout
        while not (_accepts(self.host, self.grpc_port) and _accepts(self.host, self.web_port)):
            if self.proc.poll() is not None:
                raise RuntimeError(f"rerun --serve-web exited with status {self.proc.returncode}: {self.tail()}")
            if time.monotonic() > end:
                self.stop()
                raise RuntimeError(f"rerun --serve-web was not up within {timeout:g} s: {self.tail()}")
            time.sleep(0.05)
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        for line in self.proc.stdout:
            self.output.append(line.rstrip())

    def tail(self) -> str:
        return " | ".join(line for line in self.output if line.strip())[-1500:] or "(no output)"

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> int | None:
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._reader is not None:
            self._reader.join(2.0)
        return self.proc.returncode
