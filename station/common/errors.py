"""Errors a user can cause and fix (bad file, bad value): printed without a traceback."""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input, worded for the user: what, where, and what was expected."""
