"""Reading the project's small JSON files (manifests, alignments, phoneme files) with one error form."""
from __future__ import annotations

import json
import sys
from typing import Type


def read_json(path: str, what: str = "a JSON file", error: Type[ValueError] = ValueError) -> object:
    """The document in ``path`` (UTF-8 JSON). ``error`` (ValueError or a subclass) with the
    message "<path> is not <what> (<reason>)" when the bytes are not UTF-8 JSON (an integer
    of more digits than Python converts, or nesting deeper than its recursion limit,
    included); OSError as open raises it."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except RecursionError:
        raise error(f"{path} is not {what} (nested deeper than {sys.getrecursionlimit()} levels)") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError, int digit limit
        raise error(f"{path} is not {what} ({exc})") from None
