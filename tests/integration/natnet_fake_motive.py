"""A fake Motive (the mocap hardware, mocked): NatNet command port and a 120 Hz frame stream.

It answers NAT_CONNECT with NAT_SERVERINFO on a command socket on 127.0.0.1, then streams frames
of a moving rigid body, unicast to the connecting socket or multicast to a group, in the layout
of tests/natnet_packets.py. The trajectory is known in closed form (`expected_ned`) so the test
can check every pose the station derives. It paces frames on its own clock; nothing asserts on
timing.
"""

from __future__ import annotations

import math
import socket
import threading
import time

from tests.natnet_packets import Body, FrameSpec, frame_packet, server_info_packet

RATE_HZ = 120.0
WANTED = 2
LOST_FRAMES = range(50, 55)
"""Frames in which Motive reports the wanted body with tracking valid off."""
DROPPED_FRAME = 80
"""A frame never sent (a dropout upstream)."""
GARBAGE_AT = 20
"""Before this frame a malformed datagram is sent."""
HEIGHT_M = 1.5


def motive_pose(k: int) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Frame k of the wanted body in Motive's y-up axes: drifting forward and right, turning."""
    yaw_rad = 0.01 * k  # about Motive's +y (up): the nose turns left
    position = (0.01 * k, HEIGHT_M, 0.005 * k)  # +z is the arena's right with forward = +x
    return position, (0.0, math.sin(yaw_rad / 2), 0.0, math.cos(yaw_rad / 2))


def expected_ned(k: int) -> list[float]:
    """[p_ned_m, φ, θ, ψ] the station must derive from frame k (up=y, forward=x)."""
    return [0.01 * k, 0.005 * k, -HEIGHT_M, 0.0, 0.0, -0.01 * k]


class FakeMotive(threading.Thread):
    def __init__(
        self,
        version: tuple[int, int],
        *,
        frames: int = 150,
        multicast: tuple[str, int] | None = None,
        natnet_version_reply: tuple[int, int, int, int] | None = None,
    ) -> None:
        super().__init__(name="fake-motive", daemon=True)
        self.version = version
        self.frames = frames
        self.multicast = multicast
        self.reply = natnet_version_reply or (*version, 0, 0)
        self.command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.command.bind(("127.0.0.1", 0))
        self.command.settimeout(0.05)
        self.command_port = self.command.getsockname()[1]
        self.keepalives = 0
        self.connects = 0
        self.sent = 0
        self.stop = threading.Event()
        self._client: tuple[str, int] | None = None

    def _serve_commands(self) -> None:
        try:
            data, address = self.command.recvfrom(65535)
        except (TimeoutError, OSError):
            return
        message_id = int.from_bytes(data[:2], "little")
        if message_id == 0:
            self.connects += 1
            self._client = address
            self.command.sendto(server_info_packet(self.reply), address)
        elif message_id == 10:
            self.keepalives += 1

    def _frame(self, k: int) -> bytes:
        position, quaternion = motive_pose(k)
        wanted = Body(WANTED, position, quaternion, tracking_valid=k not in LOST_FRAMES)
        spec = FrameSpec(
            frame_number=k,
            bodies=[Body(1, (3.0, 0.2, 1.0)), wanted, Body(3, (-1.0, 0.1, 0.0))],
            timestamp_s=k / RATE_HZ,
            marker_sets=[("blimp", [position] * 4), ("all", [position] * 4)],
            unlabeled=[(0.0, 0.0, 0.0)],
            labeled_markers=4,
        )
        return frame_packet(spec, self.version)

    def run(self) -> None:
        sender = self.command
        if self.multicast is not None:
            sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sender.setsockopt(
                socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1")
            )
            sender.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        try:
            while self.multicast is None and self._client is None and not self.stop.is_set():
                self._serve_commands()
            target = self.multicast or self._client
            start = time.monotonic()
            for k in range(self.frames):
                if self.stop.is_set():
                    return
                while (wait := start + k / RATE_HZ - time.monotonic()) > 0:
                    self.command.settimeout(min(wait, 0.05))
                    self._serve_commands()
                if k == GARBAGE_AT:
                    sender.sendto(b"\x07\x00\x05\x00abc", target)
                if k != DROPPED_FRAME:
                    sender.sendto(self._frame(k), target)
                    self.sent += 1
            self.command.settimeout(0.05)
            while not self.stop.is_set():
                self._serve_commands()
        finally:
            if sender is not self.command:
                sender.close()

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=5)
        self.command.close()
