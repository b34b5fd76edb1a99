"""``KEY=VALUE`` options on a command line (the CLI's ``-o``, the agents' ``--env-kwargs``):
values are JSON when they parse (numbers, lists, true), else the plain string."""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any


def option_value(text: str) -> Any:
    """One option's value: JSON when it parses (``1.0``, ``[1, 2]``, ``true``), else ``text``."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def key_value_options(pairs: Iterable[str] | None) -> dict[str, Any]:
    """``["key=value", ...]`` as a dict of :func:`option_value`; ``ValueError(pair)`` for a
    pair without ``=`` or with an empty key (the caller names its flag)."""
    options: dict[str, Any] = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(pair)
        options[key.strip()] = option_value(value)
    return options
