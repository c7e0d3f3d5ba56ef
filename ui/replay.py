"""The dashboard's replay panel (`rgblimp replay`): play, pause, a time slider and the speed.

    panel = ReplayPanel(server, replay, on_change=wake)   # in place of the operator's controls
    panel.update(snapshot)                                # each dashboard update

The panel drives a `Replay` (station/runtime/replay.py's LogReplay): Play and Pause, the slider
seeks to a log time, the number sets the speed (log seconds per second). The widgets are
viser's global ones, so every browser sees and moves the same replay. The operator's controls
(Arm, Release, Abort, Reset abort, the controller) are not built: a recorded flight has no
vehicle to command, and the panel says so ("replay").

The update thread moves the slider to the replay's time; viser calls the slider's callback for
that too (with no client), which is told apart from a browser's drag and does not seek. A
browser's move is left alone for `HOLD_S` before the slider follows the time again, so a drag in
progress is not pulled back.

Threads: viser's threads run the callbacks; they only call the replay's clock methods (a lock,
no work) and `on_change`. `update` runs on the dashboard's update thread.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import viser

from firmware_protocol.state import EULER, P_NED
from station.runtime.snapshot import StationSnapshot

STEP_S = 0.01
HOLD_S = 0.5
NO_CONTROLS = (
    "**Controls: none in replay.** Arm, Release and Abort command a vehicle; a replay shows"
    " a recorded flight and commands nothing."
)


class Replay(Protocol):
    @property
    def path(self) -> str: ...

    def play(self) -> None: ...

    def pause(self) -> None: ...

    def seek(self, t_s: float) -> None: ...

    def set_speed(self, speed: float) -> None: ...

    @property
    def clock(self) -> Any: ...


def pose_text(s: StationSnapshot) -> str:
    """The pose shown, in words (what a test and the operator read off the page)."""
    if s.pose_ned is None:
        return "pose: none yet"
    x, y, down = s.pose_ned[P_NED]
    psi = math.degrees(s.pose_ned[EULER][2])
    return f"pose: x {x:.3f} m, y {y:+.3f} m, altitude {-down:.3f} m, ψ {psi:+.1f}°"


def readout(s: StationSnapshot, start_s: float, end_s: float, playing: bool, speed: float) -> str:
    how = f"playing at ×{speed:g}" if playing else "paused"
    return f"**Log time {s.t_s:.2f} s** of {start_s:.2f} to {end_s:.2f} s, {how}\n\n{pose_text(s)}"


class ReplayPanel:
    """See the module docstring."""

    def __init__(
        self,
        server: viser.ViserServer,
        replay: Replay,
        *,
        order: float = 10.0,
        on_change: Callable[[], None] = lambda: None,
    ) -> None:
        self.replay = replay
        self._on_change = on_change
        clock = replay.clock
        self.start_s, self.end_s = clock.start_s, clock.end_s
        gui = server.gui
        self.header = gui.add_markdown(
            f"### Replay: {Path(replay.path).name}\n\n{NO_CONTROLS}", order=order
        )
        self.play_button = gui.add_button("Play", color="green", icon=viser.Icon.PLAYER_PLAY,
                                          order=order + 0.1)  # fmt: skip
        self.pause_button = gui.add_button("Pause", color="gray", icon=viser.Icon.PLAYER_PAUSE,
                                           order=order + 0.2)  # fmt: skip
        self.slider: Any = gui.add_slider(  # Any: viser types its `value` read-only
            "Log time (s)", min=_grid(self.start_s, self.start_s, down=True),
            max=_grid(self.end_s, self.start_s), step=STEP_S,
            initial_value=_grid(clock.position(), self.start_s), order=order + 0.3,
        )  # fmt: skip
        self.speed = gui.add_number("Speed (×)", initial_value=float(clock.speed), min=0.05,
                                    max=100.0, step=0.05, order=order + 0.4)  # fmt: skip
        self.readout = gui.add_markdown("", order=order + 0.5)
        self.seeks = 0
        """Seeks made from a browser's slider."""
        self._user_at = -math.inf
        self._shown = ""
        self.play_button.on_click(lambda _e: self._act(replay.play))
        self.pause_button.on_click(lambda _e: self._act(replay.pause))
        self.slider.on_update(self._slid)
        self.speed.on_update(self._speed)

    # -- viser's threads -------------------------------------------------------------------------
    def _act(self, action: Callable[[], None]) -> None:
        action()
        self._on_change()

    def _slid(self, event: Any) -> None:
        if event.client is None:  # the update thread moved it
            return
        self._user_at = time.monotonic()
        self.seeks += 1
        self._act(lambda: self.replay.seek(float(self.slider.value)))

    def _speed(self, event: Any) -> None:
        value = float(self.speed.value)
        if event.client is None or not 0 < value <= 100:
            return
        self._act(lambda: self.replay.set_speed(value))

    # -- the update thread -----------------------------------------------------------------------
    def update(self, snap: StationSnapshot) -> None:
        clock = self.replay.clock
        if time.monotonic() - self._user_at > HOLD_S:
            self.slider.value = _grid(snap.t_s, self.start_s)
        text = readout(snap, self.start_s, self.end_s, clock.playing, clock.speed)
        if text != self._shown:
            self.readout.content = text
            self._shown = text


def _grid(t_s: float, start_s: float, down: bool = False) -> float:
    """t on the slider's STEP_S grid from its minimum (the browser snaps to it)."""
    origin = math.floor(start_s / STEP_S) * STEP_S
    k = (t_s - origin) / STEP_S
    return round(origin + (math.floor(k) if down else round(k)) * STEP_S, 6)
