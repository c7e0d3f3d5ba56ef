"""A process that uses links exits promptly: closed explicitly, or forgotten and left to atexit.

The known Zenoh hazard is a process that hangs at exit because a session stayed open; the UDP one
is a receive thread blocked in recvfrom. Both children below do real traffic first.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import uuid

import pytest

from tests.integration.conftest import ROOT

CHILD = textwrap.dedent(
    """
    import sys
    from comms import open_link

    key = sys.argv[1]
    udp_rx = open_link("udp://127.0.0.1:0")
    udp_tx = open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{udp_rx.local_address[1]}")
    udp_tx.send(b"udp hello")
    assert udp_rx.recv(timeout=5.0) == b"udp hello"
    # The session hears its own publications, so one link exercises publisher and subscriber.
    zenoh_link = open_link(f"zenoh://?key={key}&listen=tcp/127.0.0.1:0&rx=cmd")
    for _ in range(100):
        zenoh_link.send(b"zenoh hello")
        item = zenoh_link.recv(timeout=0.05)
        if item is not None:
            break
    assert item == b"zenoh hello", item
    if sys.argv[2] == "close":
        for link in (udp_rx, udp_tx, zenoh_link):
            link.close()
    print("done", flush=True)
    """
)


@pytest.mark.parametrize("ending", ["close", "forget"])
def test_a_process_using_udp_and_zenoh_links_exits_promptly(ending):
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, f"exit{uuid.uuid4().hex[:8]}", ending],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        out, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"a process with {ending}d links did not exit within 20 s")
    assert proc.returncode == 0, err
    assert out.strip() == "done"
