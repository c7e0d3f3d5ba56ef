"""The operator's controls on the dashboard: buttons that follow the station's state, one browser
in control at a time, confirmations, the Abort hotkey, and (simulation) fly again.

    controls = Controls(server, station, controllers=OPERATOR_CHOICES, simulation=None)
    ...
    controls.update(snapshot)   # from the dashboard's update thread, at its rate

* **Buttons follow the state machine.** Each browser's Arm, Release, Reset abort and controller
  choice are disabled whenever the station would refuse them (`StationSnapshot.refusals`, from
  `FlightStateMachine.refusal`, the very rule `apply_intent` applies), with the reason written
  under the button and as its hover hint. A click that races a state change is still judged by
  the station, and refused there in words.
* **Abort is always enabled**, in every browser (watching ones too: whoever sees the blimp go
  wrong must be able to stop it), first in the panel, red, and on a hotkey: Escape, through
  viser's command palette (`GuiApi.add_command(hotkey=...)`, viser 1.1; the palette, Ctrl/Cmd+K,
  lists it too). Escape, because no browser gives it a meaning on a focused button (Space or
  Enter would also press the button that has the focus, e.g. Arm), and it is the key an
  operator's hand finds without looking.
* **Arm and Release ask for a confirmation** in a modal of the browser that clicked: only its
  "Confirm" sends the intent; Cancel (or closing it) sends nothing.
* **One browser holds control.** The first browser to connect holds it; every other one watches:
  it sees the same state (the snapshot is the station's, one for all), its buttons other than
  Abort disabled with the reason, and a "Take control" button. Taking control hands it over at
  once; the browser that held it is told so in its panel, by whom and when. A holder that
  disconnects leaves control free for the next browser that connects or takes it. The holder is
  also checked when an intent arrives (a disabled button in the page is not a lock).
* **Fly again (simulation).** Given a `Simulation` (`rgblimp fly --manual`), the holder picks a
  wind scenario and presses "Fly again": `Simulation.fly_again(wind)` is called, which only
  enqueues the request (station/commands/fly.py restarts the emulated vehicle with that wind
  and a new station against it, keeping this dashboard and its browsers); refused while the
  vehicle is ARMED or FLYING.

Threads: viser's threads run the connect and click callbacks; they build a browser's widgets or
enqueue an intent with `station.submit`, nothing else. `update` runs on the dashboard's update
thread and sends a widget property only when it changed. A lock guards the browsers and the
holder between them.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import viser

from station.runtime.flight_state import Intent, IntentKind
from station.runtime.snapshot import StationSnapshot

ABORT_HOTKEY: Literal["escape"] = "escape"
ABORT_LABEL = "ABORT (Esc)"
CONFIRM = {
    IntentKind.ARM: (
        "Arm the vehicle?",
        "The device arms and the propeller runs at the take-off thrust while the blimp is still"
        " in the releaser.",
        "Confirm arm",
    ),
    IntentKind.RELEASE: (
        "Release the vehicle?",
        "The releaser lets the blimp go and the controller flies it until the arena's end, its"
        " lateral limit or an abort.",
        "Confirm release",
    ),
}
FLYING_STATES = ("ARMED", "FLYING")


class Station(Protocol):
    def submit(self, intent: Intent) -> None: ...

    def snapshot(self) -> StationSnapshot: ...


@dataclass(frozen=True)
class Simulation:
    """What `rgblimp fly --manual` offers the operator: fly again, in a wind of their choice."""

    winds: tuple[str, ...]
    wind: str
    """The wind of the flight now set up (the dropdown's first value)."""
    fly_again: Callable[[str], None]
    """Asks for another flight in this wind; called on viser's thread, so it only enqueues."""


def watching_reason(holder: int | None) -> str:
    if holder is None:
        return "watching: no browser holds control; Take control to fly from here"
    return f"watching: browser #{holder} holds control; Take control to fly from here"


def fly_again_refusal(snap: StationSnapshot) -> str:
    if snap.state in FLYING_STATES:
        return f"fly again refused while {snap.state}: abort, or let the flight end, first"
    return ""


def button_reasons(
    snap: StationSnapshot, holds_control: bool, holder: int | None
) -> dict[str, str]:
    """Why each control is disabled for one browser ("" when enabled): the station's refusal,
    else the browser's not holding control. Abort is never disabled."""
    watching = "" if holds_control else watching_reason(holder)
    out = {"abort": ""}
    for kind in (IntentKind.ARM, IntentKind.RELEASE, IntentKind.RESET_ABORT, IntentKind.MODE):
        refused = snap.refusals.get(kind.value, "") if snap.refusals else ""
        out[kind.value] = refused or watching
    out["fly-again"] = fly_again_refusal(snap) or watching
    out["take-control"] = "you hold control" if holds_control else ""
    return out


@dataclass
class _Browser:
    """One connected browser's widgets and what was last sent to them."""

    client: viser.ClientHandle
    header: Any = None
    buttons: dict[str, Any] = field(default_factory=dict)
    reasons: dict[str, Any] = field(default_factory=dict)
    mode: Any = None
    wind: Any = None
    notice: str = ""
    sent: dict[str, Any] = field(default_factory=dict)


class Controls:
    """See the module docstring."""

    def __init__(
        self,
        server: viser.ViserServer,
        station: Station,
        *,
        controllers: Sequence[str] = (),
        simulation: Simulation | None = None,
        order: float = 10.0,
        on_intent: Callable[[], None] = lambda: None,
    ) -> None:
        self.server = server
        self.station = station
        self._on_intent = on_intent
        """Called (on viser's threads) after each intent submitted: the dashboard's cue to
        redraw soon."""
        self.controllers = tuple(controllers)
        self.simulation = simulation
        self.order = order
        self._lock = threading.Lock()
        self._browsers: dict[int, _Browser] = {}
        self.holder: int | None = None
        self.handovers: list[tuple[int | None, int]] = []
        """(from, to) browser ids of every change of control, in order."""
        self.cancelled = 0
        """Confirmations cancelled (nothing sent for them)."""
        abort = server.gui.add_command(
            "Abort the flight", description="Abort: works in every state, latches",
            hotkey=ABORT_HOTKEY,
        )  # fmt: skip
        abort.on_trigger(lambda _event: self._abort())
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    # -- viser's threads -------------------------------------------------------------------------
    def _submit(self, intent: Intent) -> None:
        self.station.submit(intent)
        self._on_intent()

    def _abort(self) -> None:
        self._submit(Intent(IntentKind.ABORT))

    def _connect(self, client: viser.ClientHandle) -> None:
        browser = _Browser(client)
        gui = client.gui
        o = self.order
        browser.header = gui.add_markdown("", order=o)
        abort = gui.add_button(
            ABORT_LABEL, color="red", icon=viser.Icon.HAND_STOP, order=o + 0.1,
            hint="Abort now, in any state (Escape key); latches until reset",
        )  # fmt: skip
        abort.on_click(lambda _event: self._abort())
        take = gui.add_button("Take control", color="orange", icon=viser.Icon.LOCK,
                              order=o + 0.2)  # fmt: skip
        take.on_click(lambda event: self._take(event.client_id))
        browser.buttons = {"abort": abort, "take-control": take}
        rows: list[tuple[str, str, Any, IntentKind | None]] = [
            ("arm", "Arm", "green", IntentKind.ARM),
            ("release", "Release", "blue", IntentKind.RELEASE),
            ("reset-abort", "Reset abort", "gray", IntentKind.RESET_ABORT),
        ]
        for k, (key, label, color, kind) in enumerate(rows):
            button = gui.add_button(label, color=color, order=o + 1 + k)
            button.on_click(self._on_click(kind, client.client_id))
            browser.buttons[key] = button
            browser.reasons[key] = gui.add_markdown("", order=o + 1.5 + k, visible=False)
        if self.controllers:
            snap = self.station.snapshot()
            initial = snap.controller if snap.controller in self.controllers else None
            mode = gui.add_dropdown(
                "Controller", self.controllers, initial_value=initial or self.controllers[0],
                order=o + 5,
            )  # fmt: skip
            mode.on_update(lambda event: self._mode(event.client_id, str(mode.value)))
            browser.mode = mode
            browser.buttons["mode"] = mode
            browser.reasons["mode"] = gui.add_markdown("", order=o + 5.5, visible=False)
        sim = self.simulation
        if sim is not None:
            browser.wind = gui.add_dropdown("Wind (next flight)", sim.winds,
                                            initial_value=sim.wind, order=o + 6)  # fmt: skip
            again = gui.add_button("Fly again", color="teal", icon=viser.Icon.REFRESH,
                                   order=o + 6.2)  # fmt: skip
            again.on_click(lambda event: self._fly_again(event.client_id))
            browser.buttons["fly-again"] = again
            browser.reasons["fly-again"] = gui.add_markdown("", order=o + 6.5, visible=False)
        with self._lock:
            self._browsers[client.client_id] = browser
            if self.holder is None:
                self._hand_to(client.client_id)
        self.update(self.station.snapshot())

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._browsers.pop(client.client_id, None)
            if self.holder == client.client_id:
                self.holder = None

    def _holds(self, client_id: int | None) -> bool:
        with self._lock:
            return client_id is not None and client_id == self.holder

    def _on_click(self, kind: IntentKind | None, client_id: int) -> Callable[[Any], None]:
        def click(_event: Any) -> None:
            if kind is None or not self._holds(client_id):
                return
            if kind in CONFIRM:
                self._confirm(kind, client_id)
            else:
                self._submit(Intent(kind))

        return click

    def _confirm(self, kind: IntentKind, client_id: int) -> None:
        with self._lock:
            browser = self._browsers.get(client_id)
        if browser is None:
            return
        title, text, label = CONFIRM[kind]
        with browser.client.gui.add_modal(title) as modal:
            browser.client.gui.add_markdown(text)
            ok = browser.client.gui.add_button(label, color="green")
            cancel = browser.client.gui.add_button("Cancel", color="gray")

        def confirmed(_event: Any) -> None:
            modal.close()
            if self._holds(client_id):  # control may have been taken while it was open
                self._submit(Intent(kind))

        def cancelled(_event: Any) -> None:
            modal.close()
            self.cancelled += 1
            browser.notice = f"{kind.value} cancelled: nothing sent"

        ok.on_click(confirmed)
        cancel.on_click(cancelled)

    def _mode(self, client_id: int | None, name: str) -> None:
        if client_id is None or not self._holds(client_id):
            return
        if name != self.station.snapshot().controller:
            self._submit(Intent(IntentKind.MODE, name))

    def _fly_again(self, client_id: int | None) -> None:
        sim = self.simulation
        if sim is None or not self._holds(client_id):
            return
        with self._lock:
            browser = self._browsers.get(client_id) if client_id is not None else None
        if browser is None or fly_again_refusal(self.station.snapshot()):
            return
        sim.fly_again(str(browser.wind.value))

    def _take(self, client_id: int | None) -> None:
        if client_id is None:
            return
        with self._lock:
            if client_id in self._browsers and client_id != self.holder:
                self._hand_to(client_id)
        self.update(self.station.snapshot())

    def _hand_to(self, client_id: int) -> None:
        """Under the lock: `client_id` holds control now; the previous holder is told."""
        previous, self.holder = self.holder, client_id
        self.handovers.append((previous, client_id))
        if previous is not None and previous in self._browsers:
            stamp = time.strftime("%H:%M:%S")
            told = f"control handed over to browser #{client_id} at {stamp}: you are watching"
            self._browsers[previous].notice = told
        self._browsers[client_id].notice = ""

    # -- the update thread -----------------------------------------------------------------------
    def update(self, snap: StationSnapshot) -> None:
        """Every browser's widgets from one snapshot; only changed properties are sent."""
        with self._lock:
            browsers = list(self._browsers.items())
            holder = self.holder
        for client_id, browser in browsers:
            holds = client_id == holder
            reasons = button_reasons(snap, holds, holder)
            role = "you hold control" if holds else watching_reason(holder)
            header = f"### {snap.state}\n\nBrowser #{client_id}: {role}"
            if snap.abort_reason:
                header += f"\n\n**Abort latched:** {snap.abort_reason}"
            if browser.notice:
                header += f"\n\n_{browser.notice}_"
            if self._set(browser, "header", browser.header, "content", header):
                browser.client.flush()  # a new state goes out now, not in viser's next window
            for key, button in browser.buttons.items():
                why = reasons.get(key, "")
                self._set(browser, key, button, "disabled", bool(why) and key != "abort")
                label = browser.reasons.get(key)
                if label is not None:
                    self._set(browser, f"{key}.why", label, "content", f"_{why}_" if why else "")
                    self._set(browser, f"{key}.shown", label, "visible", bool(why))
            if browser.mode is not None and snap.controller in self.controllers:
                self._set(browser, "mode.value", browser.mode, "value", snap.controller)

    @staticmethod
    def _set(browser: _Browser, key: str, handle: Any, prop: str, value: Any) -> bool:
        """Send `value` unless it was the last sent; whether it was sent."""
        if browser.sent.get(key, object()) == value:
            return False
        setattr(handle, prop, value)
        browser.sent[key] = value
        return True
