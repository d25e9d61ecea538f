"""CURVE keys for graphs that cross hosts: ``gambol keys DIR`` makes them, launch files name DIR.

DIR holds ``server.key`` (the graph's server keypair, shared by every node's publisher socket),
``client.key`` (the keypair this host's subscribers use) and ``allowed/*.pub`` (public keys of the
clients admitted; the local client is always admitted).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import zmq


def make_keys(keys_dir: str | Path, extra_clients: int = 0) -> Path:
    d = Path(keys_dir)
    (d / "allowed").mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    for name in ("server", "client", *[f"client{i}" for i in range(1, extra_clients + 1)]):
        pub, sec = zmq.curve_keypair()
        path = d / f"{name}.key"
        path.write_text(json.dumps({"public": pub.decode(), "secret": sec.decode()}))
        os.chmod(path, 0o600)
        if name.startswith("client"):
            (d / "allowed" / f"{name}.pub").write_text(pub.decode())
    return d


def load_curve_config(keys_dir: str | Path) -> dict[str, Any]:
    d = Path(keys_dir)
    try:
        server = json.loads((d / "server.key").read_text())
        client = json.loads((d / "client.key").read_text())
    except OSError as exc:
        raise ValueError(f"{d}: CURVE keys missing ({exc.strerror}); make them with 'gambol keys {d}'") from None
    allowed = [p.read_text().strip() for p in sorted((d / "allowed").glob("*.pub"))]
    return {"server_public": server["public"], "server_secret": server["secret"],
            "client_public": client["public"], "client_secret": client["secret"], "allowed_clients": allowed}
