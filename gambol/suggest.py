"""'Did you mean ...?' for names a user types (poses, launch files, joints, bodies, nodes, topics)."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def close_matches(name: str, known: Iterable[str], n: int = 3) -> list[str]:
    """The known names closest to `name` (case-insensitive), best first; empty when none is close."""
    known = list(dict.fromkeys(str(k) for k in known))
    by_lower: dict[str, str] = {}
    for k in known:
        by_lower.setdefault(k.lower(), k)
    hits = difflib.get_close_matches(name.lower(), list(by_lower), n=n, cutoff=0.6)
    return [by_lower[h] for h in hits]


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'Punch'?)`` or an empty string: to append to an 'unknown NAME' message."""
    hits = close_matches(name, known)
    if not hits:
        return ""
    return " (did you mean " + " or ".join(repr(h) for h in hits) + "?)"
