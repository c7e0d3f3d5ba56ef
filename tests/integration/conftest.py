"""Shared helpers for link integration tests: free ports and the echo child process."""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from comms import LinkOpenError

CHILD = Path(__file__).with_name("link_echo_child.py")
ROOT = Path(__file__).resolve().parents[2]


def free_tcp_port() -> int:
    """A TCP port free right now on 127.0.0.1 (callers retry if another test takes it first)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class EchoChild:
    """The echo child process; `port` is its bound UDP port (0 for Zenoh)."""

    def __init__(self, uri: str, *extra: str) -> None:
        # The child runs as a script, so its sys.path starts in tests/; ROOT first makes it test
        # this checkout even where a non-editable install of the project is also present.
        env = dict(
            os.environ,
            PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
        )
        self.proc = subprocess.Popen(
            [sys.executable, str(CHILD), uri, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env=env,
        )
        readable, _, _ = select.select([self.proc.stdout], [], [], 20.0)
        line = self.proc.stdout.readline() if readable else ""
        if not line.startswith("ready"):
            self.proc.kill()
            raise RuntimeError(f"echo child failed: {line!r} {self.proc.stderr.read()}")
        self.port = int(line.split()[1])

    def finish(self, timeout: float = 20.0) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out, err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


@pytest.fixture
def echo_child():
    children: list[EchoChild] = []

    def start(uri: str, *extra: str) -> EchoChild:
        child = EchoChild(uri, *extra)
        children.append(child)
        return child

    yield start
    for child in children:
        child.kill()


def start_with_free_port(start, make_uri, *extra: str, attempts: int = 5):
    """Call start(make_uri(port), *extra) on fresh ports until one is not taken meanwhile."""
    last: Exception | None = None
    for _ in range(attempts):
        try:
            return start(make_uri(free_tcp_port()), *extra)
        except (RuntimeError, LinkOpenError) as exc:
            if "in use" not in str(exc):
                raise
            last = exc
    raise AssertionError(f"no free port after {attempts} attempts: {last}")


def echo_and_quit(link, child: EchoChild, count: int = 50) -> dict:
    """Send `count` payloads one at a time, each must come back; then stop the child and return
    its final link statistics."""
    for i in range(count):
        payload = f"frame {i}".encode()
        link.send(payload)
        assert link.recv(timeout=5.0) == payload
    link.send(b"quit")
    code, out, err = child.finish()
    assert code == 0, err
    return json.loads(out.strip().splitlines()[-1])


def exchange_until_echo(link, payload: bytes = b"ping", timeout: float = 10.0):
    """Send `payload` until something comes back (Zenoh routes converge after open)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        link.send(payload)
        item = link.recv(timeout=0.05)
        if item is not None:
            return item
    raise AssertionError(f"no echo on {link.uri} within {timeout} s")
