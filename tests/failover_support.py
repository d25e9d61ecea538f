"""Helpers for the tests of a reactive node that dies (tests/test_reactive_failover.py and the older kill tests)."""

from __future__ import annotations

from pathlib import Path


def without_recovery(src: Path, dst_dir: Path) -> Path:
    """``src`` with its `respawn:` and `standby:` lines taken out: the graph as it was before restart and hot
    standby, where a killed controller simply lapses to the lower layers (what the older kill tests check)."""
    lines = [line for line in src.read_text().splitlines()
             if not line.lstrip().startswith(("respawn:", "standby:"))]
    dst = dst_dir / f"{src.stem}_no_recovery.yaml"
    dst.write_text("\n".join(lines) + "\n")
    return dst
