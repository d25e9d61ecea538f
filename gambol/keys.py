"""CURVE keys for graphs that cross hosts: ``gambol keys DIR`` makes them, launch files name DIR.

DIR holds ``server.key`` (the graph's server keypair, shared by every node's publisher socket),
``client.key`` (the keypair this host's subscribers use) and ``allowed/*.pub`` (public keys of the
clients admitted; the local client is always admitted). The ``.key`` files hold secrets: they are made
readable by their owner only, and a graph refuses to start on one that others can read (as ssh refuses a
private key that is not private).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

import zmq

MAX_CLIENTS = 1000  # extra client keypairs one `gambol keys` makes
Z85 = frozenset("0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#")


def make_keys(keys_dir: str | Path, extra_clients: int = 0, force: bool = False) -> Path:
    """Make the keypairs in ``keys_dir``. Keys already there are kept unless ``force`` (new keys lock out every
    host that holds the old ones): ValueError naming them. With ``force`` the admitted keys this command made
    before (``allowed/client*.pub``) go too, so a replaced client is no longer admitted."""
    if isinstance(extra_clients, bool) or not 0 <= extra_clients <= MAX_CLIENTS:
        raise ValueError(f"--clients {extra_clients}: 0 to {MAX_CLIENTS} extra client keypairs")
    d = Path(keys_dir)
    if d.exists() and not d.is_dir():
        raise ValueError(f"{d}: is a file, not a folder for the keys")
    there = sorted(p.name for p in d.glob("*.key")) if d.is_dir() else []
    if there and not force:
        raise ValueError(f"{d}: already holds CURVE keys ({', '.join(there)}); new ones would lock out every host "
                         "that has these: give --force to replace them, or another folder")
    (d / "allowed").mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    if force:
        for old in [*d.glob("*.key"), *(d / "allowed").glob("client*.pub")]:
            old.unlink()
    for name in ("server", "client", *[f"client{i}" for i in range(1, extra_clients + 1)]):
        pub, sec = zmq.curve_keypair()
        _write_private(d / f"{name}.key", json.dumps({"public": pub.decode(), "secret": sec.decode()}))
        if name.startswith("client"):
            (d / "allowed" / f"{name}.pub").write_text(pub.decode())
    return d


def _write_private(path: Path, text: str) -> None:
    """``text`` into ``path``, readable by its owner only from the moment it exists."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)   # an existing file keeps its mode through O_CREAT
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def _z85_problem(value: Any) -> str:
    if not isinstance(value, str):
        return f"is {type(value).__name__}, not a key"
    if len(value) != 40 or not set(value) <= Z85:
        return f"is not a 40-character Z85 CURVE key (got {len(value)} characters)"
    return ""


def _key_file(path: Path) -> dict[str, str]:
    try:
        mode = path.stat().st_mode
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path.parent}: CURVE keys missing ({path.name}: {exc.strerror}); make them with "
                         f"'gambol keys {path.parent}'") from None
    except (ValueError, UnicodeDecodeError):
        doc = None
    if not isinstance(doc, dict) or not {"public", "secret"} <= set(doc):
        raise ValueError(f"{path}: not a CURVE key file (JSON {{\"public\": ..., \"secret\": ...}}, as 'gambol keys' "
                         "writes it)")
    for field in ("public", "secret"):
        problem = _z85_problem(doc[field])
        if problem:
            raise ValueError(f"{path}: '{field}' {problem}")
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"{path}: holds a secret key and others can read it (mode {stat.S_IMODE(mode):o}): "
                         f"chmod 600 {path}")
    return doc


def load_curve_config(keys_dir: str | Path) -> dict[str, Any]:
    """The keys a graph's buses use; a missing, malformed or not private key file, or an admitted key that is not
    one, is a ValueError naming the file."""
    d = Path(keys_dir)
    server = _key_file(d / "server.key")
    client = _key_file(d / "client.key")
    allowed = []
    for p in sorted((d / "allowed").glob("*.pub")):
        try:
            key = p.read_text().strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{p}: cannot read the admitted client key: {exc}") from None
        problem = _z85_problem(key)
        if problem:
            raise ValueError(f"{p}: the admitted client key {problem}")
        allowed.append(key)
    return {"server_public": server["public"], "server_secret": server["secret"],
            "client_public": client["public"], "client_secret": client["secret"], "allowed_clients": allowed}
