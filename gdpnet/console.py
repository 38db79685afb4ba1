"""The commands' status lines on stderr.

A progress line is rewritten in place (``\\r`` and no newline) until it is ended; any
other message first ends an open progress line, so an error never lands at the end of
"predict: 12/75 frames". The commands build their progress callbacks on these functions.
"""
from __future__ import annotations

import sys

_line_open = False


def progress(text: str, end: bool = False) -> None:
    """Shows ``text`` as the current progress line; ``end`` finishes the line."""
    global _line_open
    print("\r" + text, end="\n" if end else "", file=sys.stderr, flush=True)
    _line_open = not end


def end_line() -> None:
    """Finishes an open progress line (a newline); nothing when none is open."""
    global _line_open
    if _line_open:
        print(file=sys.stderr, flush=True)
    _line_open = False


def say(text: str) -> None:
    """One whole line on stderr, after ending an open progress line."""
    end_line()
    print(text, file=sys.stderr, flush=True)
