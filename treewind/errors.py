"""Errors that reach the user as a one-paragraph message and a non-zero exit code.

Anything raised as a `TreewindInputError` is the user's input being wrong (a config
key, a command-line value, a file that cannot be read): the CLI prints its message and
exits with status 2, never a traceback. Any other exception is a bug in treewind.
"""

import math
from typing import Any

#: Most characters of a bad value quoted in a message (`excerpt`).
EXCERPT_CHARS = 60


class TreewindInputError(Exception):
    """Bad input from the user: the message says what, where and what is allowed."""


def excerpt(value: Any, limit: int = EXCERPT_CHARS) -> str:
    """repr(value) for a message, at most `limit` characters of it: a 300 kB string is
    quoted as its first characters and its length, a huge integer by its digits. Every
    message that quotes a value read from the user's input quotes it through here."""
    if isinstance(value, int) and not isinstance(value, bool):
        if value.bit_length() > 3 * limit:  # past ~54 digits (or repr's limit)
            return f"an integer of about {value.bit_length() * math.log10(2):,.0f} digits"
    if isinstance(value, str | bytes) and len(value) > limit:
        unit = "characters" if isinstance(value, str) else "bytes"
        return f"{value[:limit]!r}… ({len(value):,} {unit})"
    return short(repr(value), limit)


def short(text: str, limit: int = EXCERPT_CHARS) -> str:
    """`text`, or its first `limit` characters and its length when it is longer."""
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text):,} characters)"
