"""Real ``vpcro serve`` processes on free loopback ports, for tests that go over HTTP."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from typing import Any, Iterator


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Server:
    url: str
    process: subprocess.Popen

    def call(self, method: str, path: str, body: Any = None, *, raw: bytes | None = None,
             headers: dict[str, str] | None = None) -> tuple[int, Any]:
        """``(status, parsed JSON body)`` of one request; errors are answers too. A header
        given as None is not sent."""
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        sent = {"Content-Type": "application/json", **(headers or {})}
        req = urllib.request.Request(self.url + path, data=data, method=method,
                                     headers={k: v for k, v in sent.items() if v is not None})
        try:
            with urllib.request.urlopen(req, timeout=30) as resp:
                status, payload = resp.status, resp.read()
        except urllib.error.HTTPError as exc:
            status, payload = exc.code, exc.read()
        return status, json.loads(payload) if payload else None


@contextlib.contextmanager
def serving(*args: str, env: dict[str, str] | None = None, timeout: float = 120.0,
            ready: bool = True) -> Iterator[Server]:
    """Run ``vpcro serve ARGS`` on a free port until the block ends; fail if it never answers
    (within ``timeout`` seconds: generous, for a loaded machine). ``ready=False``: the block
    starts at once, and may ``wait_ready`` itself."""
    port = free_port()
    child_env = {k: v for k, v in os.environ.items()
                 if k not in ("VPCRO_NETWORK", "VPCRO_API_KEY", "VPCRO_SERVE_CONFIG")}
    child_env["VPCRO_NETWORK"] = "helsinki"  # the city the service tests' node ids are from
    child_env.update(env or {})
    proc = subprocess.Popen([sys.executable, "-m", "vpcro", "serve", "--port", str(port), *args],
                            env=child_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    server = Server(f"http://127.0.0.1:{port}", proc)
    try:
        if ready:
            wait_ready(server, timeout)
        yield server
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def wait_ready(server: Server, timeout: float = 120.0) -> None:
    """Wait until the server answers ``/healthz``; fail if it exits or does not within
    ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        proc = server.process
        if proc.poll() is not None:
            raise RuntimeError(f"vpcro serve exited {proc.returncode}: {proc.stderr.read()}")
        try:
            if server.call("GET", "/healthz")[0] == 200:
                return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError("vpcro serve did not answer /healthz in time")
        time.sleep(0.1)
