"""The dashboard's instruments: flight timer, distance to the lateral limit, link and mocap
health with the age of their last frame, battery, the device line, the command in force, and the
event list (the station's last 50 state changes, refusals, Nacks, vetoes, with their times).

Health is colour-coded: a coloured disc and word before each line (green OK, amber LATE, red LOST
or never heard), so it reads at a glance and still says why in words. The panels are HTML
(viser's `add_html`: the page's fonts have no colour emoji, and its markdown has no colours);
every text from the station is escaped. The thresholds are the safety
supervisor's (station/flight/safety.py): a pose older than `mocap_hold_s` is late (the command is
held), older than `mocap_timeout_s` lost (the flight aborts); a device frame older than
`DEVICE_LATE_S` is late (5 telemetry periods), older than `link_timeout_s` lost.

A device that has gone silent is not shown as what it last said: its line says how long it has
been silent and what it last reported. A command is shown as in force only while the station is
sending it; after an abort or the end of a flight it is shown as the last one sent, with its age.

Threads: `Instruments.update` runs on the dashboard's update thread; the texts are pure functions
of the snapshot (tested without a browser), and a text is sent only when it changed.
"""

from __future__ import annotations

import html
from collections.abc import Sequence

import viser

from station.flight.safety import SafetyLimits
from station.runtime.snapshot import StationSnapshot

OK, LATE, LOST, NONE = "OK", "LATE", "LOST", "–"
_COLOURS = {OK: "#2b8a3e", LATE: "#e67700", LOST: "#c92a2a", NONE: "#868e96"}


def light(word: str, level: str | None = None) -> str:
    """A coloured disc and the word, as HTML, in the colour of `level` (default: the word's)."""
    colour = _COLOURS[level or word]
    return (
        f'<span style="display:inline-block;width:0.75em;height:0.75em;border-radius:50%;'
        f'background:{colour};vertical-align:middle"></span>'
        f' <b style="color:{colour}">{word}</b>'
    )


def _p(*rows: str) -> str:
    return "".join(f'<p style="margin:0.2em 0">{row}</p>' for row in rows)


def _e(text: object) -> str:
    return html.escape(str(text))


DEVICE_LATE_S = 0.1
LIMIT_NEAR_M = 0.5
"""Closer than this to the lateral limit is shown red (amber within twice it)."""
EVENTS_SHOWN = 50


def _age(age_s: float | None) -> str:
    return "never" if age_s is None else f"{age_s:.1f} s ago" if age_s >= 0.1 else "now"


def health_light(age_s: float | None, late_s: float, lost_s: float) -> str:
    """OK, LATE or LOST for a frame `age_s` old (None: never heard: LOST)."""
    if age_s is None or age_s >= lost_s:
        return LOST
    return LATE if age_s >= late_s else OK


def _triple(values: Sequence[float] | None) -> str:
    if values is None:
        return "–"
    f, dx, dy = values
    return f"F {f:.1f} gf, δx {dx:+.1f} mm, δy {dy:+.1f} mm"


def flight_html(s: StationSnapshot) -> str:
    if s.flight_t_s is None:
        timer = "Flight timer: not released yet"
    else:
        timer = f"Flight timer: <b>{s.flight_t_s:.1f} s</b>" + (" (over)" if s.flight_over else "")
    rows = [timer + (f" · phase {_e(s.phase)}" if s.phase else "")]
    limit = s.lateral_limit_m
    if s.pose_ned is not None and limit is not None:
        y = s.pose_ned[1]
        margin = limit - abs(y)
        level = LOST if margin < LIMIT_NEAR_M else LATE if margin < 2 * LIMIT_NEAR_M else OK
        word = {OK: OK, LATE: "NEAR", LOST: "CLOSE"}[level]
        rows.append(
            f"{light(word, level)} Lateral limit: <b>{margin:.2f} m</b> to go"
            f" (y = {y:+.2f} m, limit ±{limit:g} m)"
        )
    else:
        rows.append(f"{light(NONE)} Lateral limit: no pose yet")
    return _p(*rows)


def device_line(s: StationSnapshot, limits: SafetyLimits) -> str:
    """The device's identity and what it reports, or how long it has been silent (HTML)."""
    who = "Device" if s.device_id is None else f"Device {s.device_id}"
    if s.boot_id is not None:
        who += f" (boot {s.boot_id})"
    age = s.telemetry_age_s
    if age is None or not s.device_state:
        return f"{light(LOST)} {who}: no telemetry yet"
    word = health_light(age, DEVICE_LATE_S, limits.link_timeout_s)
    said = f"{_e(s.device_state)} (watchdog {_e(s.watchdog or '?')})"
    if word == LOST:
        return f"{light(LOST)} {who}: <b>silent for {age:.1f} s</b>; it last reported {said}"
    return f"{light(word)} {who}: {said}, telemetry {_age(age)}"


def battery_line(s: StationSnapshot, limits: SafetyLimits, min_ready_v: float | None) -> str:
    """The battery against the vehicle file's readiness threshold ([battery] min_ready_v): OK at
    or above it, LOW (red) below it, grey while unknown or without a threshold."""
    if s.battery_v is None:
        return f"{light(NONE)} Battery: not reported yet"
    stale = s.telemetry_age_s is not None and s.telemetry_age_s >= limits.link_timeout_s
    text = f"Battery: <b>{s.battery_v:.2f} V</b>" + (" (last reported)" if stale else "")
    if min_ready_v is None:
        return f"{light(NONE)} {text}"
    if s.battery_v < min_ready_v:
        return f"{light('LOW', LOST)} {text}, below the {min_ready_v:.2f} V a flight needs"
    return f"{light(OK)} {text} (flies at ≥ {min_ready_v:.2f} V)"


def health_html(s: StationSnapshot, limits: SafetyLimits, min_ready_v: float | None = None) -> str:
    link = s.link or {}
    rtt = link.get("rtt_last_ms")
    rows = [device_line(s, limits)]
    if s.link or s.link_age_s is not None:
        word = health_light(s.link_age_s, DEVICE_LATE_S, limits.link_timeout_s)
        lost = link.get("lost", 0)
        rows.append(
            f"{light(word)} Link: last frame {_age(s.link_age_s)}, round trip"
            f" {'–' if rtt is None else f'{rtt:.1f} ms'}, lost {lost}"
            f" of {link.get('frames_received', 0) + lost}"
        )
    word = health_light(s.mocap_age_s, limits.mocap_hold_s, limits.mocap_timeout_s)
    rate = s.rates_hz.get("mocap")
    rows.append(
        f"{light(word)} Mocap: last pose {_age(s.mocap_age_s)}"
        + ("" if rate is None else f", {rate:.0f} Hz")
    )
    if s.truth_age_s is not None:
        word = health_light(s.truth_age_s, 0.2, 1.0)
        rows.append(f"{light(word)} Ground truth (simulation): {_age(s.truth_age_s)}")
    rows.append(battery_line(s, limits, min_ready_v))
    return _p(*rows)


def command_html(s: StationSnapshot) -> str:
    if s.command is None:
        head = "Command: none sent yet"
    elif s.command_in_force:
        head = f"Command in force: <b>{_triple(s.command)}</b>"
    else:
        age = "" if s.command_age_s is None else f", {s.command_age_s:.1f} s ago"
        head = f"No command in force ({_e(s.state)}); last sent {_triple(s.command)}{age}"
    return _p(head, f"Device applies: {_triple(s.applied)}")


def collapse_repeats(events: Sequence[str]) -> list[str]:
    """Runs of the same text (after the time, "  12.34 s  ") as one line, the newest's time,
    "(×N)" after it: a burst of 20 identical Nacks does not push the rest out of view."""
    out: list[str] = []
    runs: list[int] = []
    for event in events:
        if out and out[-1].split(" s  ", 1)[-1] == event.split(" s  ", 1)[-1]:
            out[-1], runs[-1] = event, runs[-1] + 1
        else:
            out.append(event)
            runs.append(1)
    return [e if n == 1 else f"{e} (×{n})" for e, n in zip(out, runs, strict=True)]


def events_html(events: Sequence[str]) -> str:
    """The events, newest first, preformatted (the times line up), scrolling past 12 lines."""
    if not events:
        return _p("No events yet.")
    shown = "\n".join(_e(e) for e in collapse_repeats(events[-EVENTS_SHOWN:])[::-1])
    return (
        '<pre style="margin:0;max-height:16em;overflow:auto;font-size:0.8em;'
        f'white-space:pre-wrap">{shown}</pre>'
    )


class Instruments:
    """The instrument panels of one viser server; `update(snapshot)` refreshes them."""

    def __init__(
        self,
        server: viser.ViserServer,
        limits: SafetyLimits | None = None,
        *,
        order: float | None = None,
        battery_min_v: float | None = None,
    ) -> None:
        gui = server.gui
        self.limits = limits or SafetyLimits()
        self.battery_min_v = battery_min_v
        """The vehicle file's readiness threshold, V (None: the battery is shown uncoloured)."""
        at = (lambda i: None) if order is None else (lambda i: order + i)
        self.flight = gui.add_html("", order=at(0))
        self.health = gui.add_html("", order=at(1))
        self.command = gui.add_html("", order=at(2))
        with gui.add_folder("Events (last 50, newest first)", order=at(3)):
            self.events = gui.add_html(events_html(()))
        self._shown: dict[int, str] = {}

    def update(self, s: StationSnapshot) -> None:
        for handle, text in (
            (self.flight, flight_html(s)),
            (self.health, health_html(s, self.limits, self.battery_min_v)),
            (self.command, command_html(s)),
            (self.events, events_html(s.events)),
        ):
            if self._shown.get(id(handle)) != text:
                handle.content = text
                self._shown[id(handle)] = text
