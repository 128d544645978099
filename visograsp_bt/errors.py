"""Errors that carry a message meant for the user (printed without a traceback, exit code 2)."""

from __future__ import annotations


class UserInputError(Exception):
    """Bad input from a user-written file or argument; the message names the file, item and field."""
