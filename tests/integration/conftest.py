"""Shared helpers for link integration tests: free ports and the echo child process."""

from __future__ import annotations

import select
import socket
import subprocess
import sys
from pathlib import Path

import pytest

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
        self.proc = subprocess.Popen(
            [sys.executable, str(CHILD), uri, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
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
