"""Errors raised by comms: a bad link URI, a link that cannot be opened, a send with nowhere to go.

They name the URI involved so a person reading the message knows which link failed. The station
turns them into `UserError` at the CLI boundary (comms may not import station).
"""

from __future__ import annotations


class LinkError(Exception):
    """Base class for every error comms raises on purpose."""


class LinkUriError(LinkError, ValueError):
    """The link URI is malformed or names an unknown scheme or option."""


class LinkOpenError(LinkError):
    """The link could not be set up (bind refused, endpoint unreachable, Zenoh config rejected)."""


class LinkClosedError(LinkError):
    """An operation was attempted on a link that has been closed."""


class LinkSendError(LinkError):
    """The transport refused a datagram (too large, network unreachable, no tx key)."""


class NoPeerError(LinkSendError):
    """`send` was called on a UDP link that has no peer yet (no `peer=` and nothing received)."""
