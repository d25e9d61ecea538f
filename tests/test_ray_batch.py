"""gambol batch --ray: a Ray head and a worker node (and `--ray local`) give the local pool's table; a Ray
worker killed mid-run costs one retry of its run and nothing else.

Ray rewrites 127.0.0.1 to the host's own address and listens on every interface, so every Ray process of
these tests runs inside a network namespace the test makes (`unshare --net`, only loopback up): 127.0.0.1 is
the only address there and no test traffic leaves loopback. `--pid --fork --mount-proc` too: when the
namespace's first process ends, the kernel ends every process left in it (the Ray daemons included), so
nothing outlives a test even if it fails half-way.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_batch import GRID, batch, manifest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ray = pytest.importorskip("ray", reason="the cluster extra is not installed: pip install -e '.[cluster]'")


def _unshare_works() -> str:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (util-linux, iproute2) not installed"
    r = subprocess.run(["unshare", "--net", "--pid", "--fork", "--mount-proc", "sh", "-c", "ip link set lo up"],
                       capture_output=True, text=True, timeout=30)
    return "" if r.returncode == 0 else f"cannot make a network namespace here: {r.stderr.strip()[:200]}"


WHY_NOT = _unshare_works()
pytestmark = pytest.mark.skipif(bool(WHY_NOT), reason=WHY_NOT)

PRELUDE = f"""
set -u
ip link set lo up
export RAY_USAGE_STATS_ENABLED=0 PYTHONUNBUFFERED=1
B={BIN}
# Ray's sessions in a folder of this test's own (short: Ray's socket paths must fit in 107 bytes): /tmp/ray is
# shared by every Ray on the machine, network namespace or not
export RAY_TMPDIR=$(mktemp -d /tmp/gray.XXXXXX)
trap 'rm -rf "$RAY_TMPDIR"' EXIT
# and a home of its own: Ray reads (and may write) ~/.ray/auth_token, which another cluster's token there breaks
export HOME="$RAY_TMPDIR/home"; mkdir -p "$HOME"
# Ray 2.61 turned token authentication on by default: the namespace's cluster gets a token of its own (every
# node of it reads the same ~/.ray/auth_token); older Rays have no such command and need none
$B/ray get-auth-token --generate >/dev/null 2>&1 || true
"""
HEAD = """
trap '$B/ray stop --force >/dev/null 2>&1; rm -rf "$RAY_TMPDIR"' EXIT
$B/ray start --head --node-ip-address=127.0.0.1 --port=6390 --num-cpus=1 --include-dashboard=false \
  --temp-dir="$RAY_TMPDIR" --disable-usage-stats >ray-head.log 2>&1 || {{ cat ray-head.log; exit 11; }}
$B/ray start --address=127.0.0.1:6390 --node-ip-address=127.0.0.1 --num-cpus=1 --disable-usage-stats \
  >ray-worker.log 2>&1 || {{ cat ray-worker.log; exit 12; }}
"""


def in_netns(script: str, cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    # the addresses the namespace has: the test's proof that loopback is all there is
    return subprocess.run(["unshare", "--net", "--pid", "--fork", "--mount-proc", "bash", "-c",
                           PRELUDE + "ip -o addr show | awk '{print $2, $4}' > addrs.txt\n" + script],
                          cwd=cwd, capture_output=True, text=True, timeout=timeout)


def gambol_batch(args: str) -> str:
    return (f"$B/python -m gambol.cli batch stand {' '.join(repr(a) for a in GRID)} --duration 1.5 "
            f"--no-progress {args}")


@pytest.fixture(scope="module")
def local_table(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("rb") / "local"
    r = batch("stand", *GRID, "--duration", "1.5", "--jobs", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return (out / "table.csv").read_text()


def test_ray_cluster_gives_the_local_table(local_table, tmp_path):
    out = tmp_path / "ray"
    r = in_netns(HEAD.format() + gambol_batch(f"--ray 127.0.0.1:6390 --out {out}"), tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    addrs = (tmp_path / "addrs.txt").read_text().split()
    assert set(addrs) == {"lo", "127.0.0.1/8", "::1/128"}, addrs
    assert (out / "table.csv").read_text() == local_table
    nodes = {json.loads(p.read_text())["ray_node"] for p in out.glob("runs/*/result.json")}
    assert len(nodes) == 2  # a head and a worker node, one CPU each: both ran runs
    assert "4 runs: 4 ok, 0 failed" in r.stderr


def test_ray_local_gives_the_local_table(local_table, tmp_path):
    out = tmp_path / "raylocal"
    r = in_netns(gambol_batch(f"--ray local --jobs 2 --out {out}"), tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (out / "table.csv").read_text() == local_table


KILL = """
export GAMBOL_BATCH_TMP="$PWD/tasks"
{batch} > batch.out 2> batch.err &
BATCH=$!
# wait (up to 5 min) for run 1's graph to be running on a Ray worker, then kill that Ray worker process
for _ in $(seq 6000); do
  kill -0 $BATCH 2>/dev/null || break
  for d in tasks/gambol-ray-1-*; do
    if [ -f "$d/worker.pid" ] && grep -q "running, run dir" "$d/worker.log" 2>/dev/null \
       && [ ! -f "$d/result.json" ]; then
      W=$(cat "$d/worker.pid"); RAYW=$(ps -o ppid= -p "$W" | tr -d ' ')
      echo "killing Ray worker $RAYW (parent of run 1's worker $W)" > killed.txt
      kill -9 "$RAYW"; break 2
    fi
  done
  sleep 0.05
done
wait $BATCH; echo "batch rc $?" >> killed.txt
"""


def test_killed_ray_worker_costs_one_retry(local_table, tmp_path):
    out = tmp_path / "raykill"
    r = in_netns(HEAD.format() + KILL.format(batch=gambol_batch(f"--ray 127.0.0.1:6390 --out {out}")), tmp_path)
    def text(name: str) -> str:
        return (tmp_path / name).read_text() if (tmp_path / name).exists() else ""

    killed = text("killed.txt")
    assert "killing Ray worker" in killed and "batch rc 0" in killed, killed + r.stdout + r.stderr + text("batch.err")
    m = {e["index"]: e for e in manifest(out)}
    assert m[1]["status"] == "ok" and m[1]["attempts"] == 2
    assert all(m[i]["status"] == "ok" and m[i]["attempts"] == 1 for i in (0, 2, 3))
    got, ref = (out / "table.csv").read_text().splitlines(), local_table.splitlines()
    assert got[2].replace(",ok,,2,", ",ok,,1,") == ref[2] and got[:2] == ref[:2] and got[3:] == ref[3:]
