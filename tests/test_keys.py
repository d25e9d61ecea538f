"""`gambol keys DIR` and the keys a CURVE graph loads (gambol/keys.py, docs/protocol.md section 9): keys already
made are never replaced silently (that locks out every host holding them), secrets are private from the moment
they exist, and a key file that is malformed, not private, or an admitted key that is not one is refused naming
the file, before the graph starts."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gambol.keys import load_curve_config, make_keys

ROOT = Path(__file__).resolve().parents[1]


def _gambol(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, timeout=120,
                          cwd=cwd, env={**os.environ, "MUJOCO_GL": "egl"})


def test_keys_are_not_replaced_without_force(tmp_path: Path) -> None:
    d = make_keys(tmp_path / "keys", 1)
    before = {p.name: p.read_text() for p in d.glob("*.key")}
    r = _gambol("keys", str(d))
    assert r.returncode == 2 and "already holds CURVE keys (client.key, client1.key, server.key)" in r.stderr
    assert "--force" in r.stderr and {p.name: p.read_text() for p in d.glob("*.key")} == before


def test_force_replaces_them_and_drops_the_clients_it_made_before(tmp_path: Path) -> None:
    d = make_keys(tmp_path / "keys", 3)
    (d / "allowed" / "hostb.pub").write_text(json.loads((d / "client3.key").read_text())["public"])  # a user's own
    old_server = (d / "server.key").read_text()
    r = _gambol("keys", str(d), "--force", "--clients", "1")
    assert r.returncode == 0, r.stderr
    assert (d / "server.key").read_text() != old_server
    assert sorted(p.name for p in (d / "allowed").glob("*.pub")) == ["client.pub", "client1.pub", "hostb.pub"]
    assert sorted(p.name for p in d.glob("*.key")) == ["client.key", "client1.key", "server.key"]
    assert len(load_curve_config(d)["allowed_clients"]) == 3


def test_secret_files_are_private_even_over_an_old_open_file(tmp_path: Path) -> None:
    d = tmp_path / "keys"
    d.mkdir()
    (d / "server.key").write_text("{}")
    os.chmod(d / "server.key", 0o644)
    make_keys(d, force=True)
    for p in d.glob("*.key"):
        assert stat.S_IMODE(p.stat().st_mode) == 0o600, p
    assert stat.S_IMODE(d.stat().st_mode) == 0o700


@pytest.mark.parametrize("args,words", [
    (["--clients", "-1"], "--clients -1: 0 to 1000 extra client keypairs"),
    (["--clients", "5000"], "--clients 5000: 0 to 1000"),
])
def test_absurd_client_counts_are_refused(tmp_path: Path, args: list[str], words: str) -> None:
    r = _gambol("keys", str(tmp_path / "k"), *args)
    assert r.returncode == 2 and words in r.stderr and not (tmp_path / "k").exists(), r.stderr


def test_a_file_is_not_a_keys_folder(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    r = _gambol("keys", str(tmp_path / "f"))
    assert r.returncode == 2 and "is a file, not a folder for the keys" in r.stderr, r.stderr


@pytest.mark.parametrize("damage,words", [
    (lambda d: (d / "server.key").write_text("garbage"), "server.key: not a CURVE key file"),
    (lambda d: (d / "client.key").write_text('{"public": "abc"}'), "client.key: not a CURVE key file"),
    (lambda d: (d / "client.key").write_text('{"public": "' + "x" * 40 + '", "secret": "short"}'),
     "client.key: 'secret' is not a 40-character Z85 CURVE key (got 5 characters)"),
    (lambda d: os.chmod(d / "server.key", 0o644), "server.key: holds a secret key and others can read it (mode 644)"),
    (lambda d: (d / "allowed" / "evil.pub").write_text("notakey"), "evil.pub: the admitted client key is not a"),
    (lambda d: (d / "client.key").unlink(), "CURVE keys missing (client.key"),
], ids=["garbage", "no-secret", "short-secret", "world-readable", "bad-admitted", "missing"])
def test_a_bad_key_file_is_refused_naming_it(tmp_path: Path, damage, words: str) -> None:
    d = make_keys(tmp_path / "keys")
    damage(d)
    with pytest.raises(ValueError, match=None) as err:
        load_curve_config(d)
    assert words in str(err.value), err.value


def test_a_graph_on_bad_keys_does_not_start(tmp_path: Path) -> None:
    """The launch says which key file and why, in one line, exit code 2: it said `Expecting value: line 1 column 1
    (char 0)` for a damaged key file, and started on a world-readable one."""
    d = make_keys(tmp_path / "keys")
    os.chmod(d / "server.key", 0o644)
    lf = tmp_path / "g.yaml"
    lf.write_text(textwrap.dedent("""\
        name: g
        duration: 0.2
        curve: keys
        nodes:
          - id: sim
            node: sim
            params: {scene: flat}
        """))
    r = _gambol("launch", str(lf), "--headless", "--lockstep", "--run-dir", str(tmp_path / "run"), cwd=tmp_path)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("gambol: graph")]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert any(f"chmod 600 {d / 'server.key'}" in ln and "g.yaml: curve:" in ln for ln in lines), r.stderr
