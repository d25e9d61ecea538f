"""The schema's checks on values (messages/schema.yaml `finite`, `size`, `multiple_of`): a stamp that is not
finite, a State with NaN in its physical state or arrays that do not fit its names, refused at decode naming
the field, by the C checks, the Python fast path and the reference alike, and counted as malformed by the
receiving bus (the C++ codec passes the same vectors: cpp/tests/test_codec.cpp, tests/test_cpp_codec.py)."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
import yaml

from gambol import codec
from gambol.bus import Bus
from gambol.inprocess_bus import Hub, LocalBus

VECTORS = Path(__file__).resolve().parents[1] / "messages" / "vectors"
NON_FINITE = [math.nan, math.inf, -math.inf]


def _raw(name: str) -> dict[str, Any]:
    return msgpack.unpackb((VECTORS / f"{name}.msgpack").read_bytes(), raw=False)


def _refusals(topic: str, obj: dict[str, Any]) -> list[str | None]:
    """The field each path names for obj (None: accepted): decode (C checks where built), the Python fast
    path then the reference checks (the path of a machine without a compiler)."""
    out: list[str | None] = []
    payload = msgpack.packb(obj, use_bin_type=True)
    try:
        codec.decode(topic, payload)
        out.append(None)
    except codec.DecodeError as exc:
        out.append(exc.field)
    kind = codec.schema()[obj["kind"]]
    try:
        codec._fast_decoder_py(kind)(msgpack.unpackb(payload, raw=False))
        out.append(None)
    except codec._Slow:
        try:
            codec._decode_checked(topic, msgpack.unpackb(payload, raw=False))
            out.append(None)
        except codec.DecodeError as exc:
            out.append(exc.field)
    return out


def test_the_codec_header_is_the_schemas() -> None:
    doc = yaml.safe_load(resources.files("gambol.messages").joinpath("schema.yaml").read_text())
    assert [f.name for f in codec._HEADER] == list(doc["header"])
    for f in codec._HEADER:
        assert f.type == doc["header"][f.name]["type"]
        assert f.finite == doc["header"][f.name].get("finite", False), f.name
    assert codec._HEADER[2].name == "stamp" and codec._HEADER[2].finite


@pytest.mark.parametrize("bad", NON_FINITE, ids=["nan", "inf", "-inf"])
def test_a_stamp_that_is_not_finite_is_refused_for_every_kind(bad: float) -> None:
    seen = set()
    for meta in VECTORS.glob("*.json"):
        if '"valid": true' not in meta.read_text():
            continue
        obj = _raw(meta.stem)
        seen.add(obj["kind"])
        assert _refusals("t", obj) == [None, None], meta.stem
        obj["stamp"] = bad
        assert _refusals("t", obj) == ["stamp", "stamp"], meta.stem
    assert seen == set(codec.schema())


def test_an_int_stamp_is_still_a_float() -> None:
    obj = _raw("attach_ball")
    obj["stamp"] = 2**63 - 1
    assert codec.decode("attach", msgpack.packb(obj))["stamp"] == float(2**63 - 1)


def test_every_physical_value_of_a_state_must_be_finite() -> None:
    base = _raw("state_full")
    finite = [f for f in codec.schema()["State"].fields if f.finite]
    assert {f.name for f in finite} == {"time", "q", "dq", "target", "body_pos", "body_quat", "root_vel", "com",
                                        "com_vel", "support", "standing_height"}
    for f in finite:
        for bad in NON_FINITE:
            obj = dict(base)
            if f.type == "float":
                obj[f.name] = bad
            else:
                vals = np.frombuffer(obj[f.name], "<f8").copy()
                vals[len(vals) // 2] = bad
                obj[f.name] = vals.tobytes()
            assert _refusals("state", obj) == [f.name, f.name], (f.name, bad)


def test_a_states_arrays_must_fit_its_names() -> None:
    base = _raw("state_full")
    nj, nb = len(base["joint_names"]), len(base["body_names"])
    want = {"q": nj, "dq": nj, "target": nj, "owner": nj, "body_pos": 3 * nb, "body_quat": 4 * nb, "root_vel": 6,
            "com": 3, "com_vel": 3}
    for name, n in want.items():
        for m in (n - 1, n + 1, 1):
            obj = dict(base)
            obj[name] = [0] * m if name == "owner" else np.zeros(m).tobytes()
            assert _refusals("state", obj) == [name, name], (name, m)
    odd = dict(base, support=np.zeros(5).tobytes())
    assert _refusals("state", odd) == ["support", "support"]
    # names that no longer fit the arrays: the first array sized by them is named
    assert _refusals("state", dict(base, joint_names=base["joint_names"][:-1])) == ["q", "q"]
    assert _refusals("state", dict(base, body_names=base["body_names"] + ["Extra"])) == ["body_pos", "body_pos"]


def test_the_optional_arrays_may_be_empty_and_a_big_character_is_no_error() -> None:
    base = _raw("state_full")
    empty = dict(base, target=b"", owner=[], root_vel=b"", support=b"")
    assert _refusals("state", empty) == [None, None]
    # 2000 joints and 500 bodies, all consistent: no cap beyond the topic's max_bytes
    nj, nb = 2000, 500
    big = dict(base, joint_names=[f"j{i}" for i in range(nj)], q=np.zeros(nj).tobytes(), dq=np.zeros(nj).tobytes(),
               target=np.zeros(nj).tobytes(), owner=[-1] * nj, body_names=[f"b{i}" for i in range(nb)],
               body_pos=np.zeros(3 * nb).tobytes(), body_quat=np.zeros(4 * nb).tobytes())
    assert _refusals("state", big) == [None, None]
    # the largest finite values and signed zeros are finite
    extreme = dict(base, com=np.array([1.7976931348623157e308, -0.0, 5e-324]).tobytes(), time=-1e308)
    assert _refusals("state", extreme) == [None, None]


def test_the_forged_states_of_the_sweep_are_refused_naming_the_field() -> None:
    """The attacks that knocked a balance controller out: NaN q/com/time, body_pos of length 1 for one body."""
    base = _raw("state_full")
    nan = dict(base, q=np.full(len(base["joint_names"]), np.nan).tobytes(), com=np.array(NON_FINITE).tobytes(),
               time=math.nan)
    assert _refusals("state", nan) == ["time", "time"]  # the first bad field in schema order
    one = dict(base, body_names=["Pelvis"], body_pos=np.ones(1).tobytes(), body_quat=np.array([1.0, 0, 0, 0]).tobytes())
    assert _refusals("state", one) == ["body_pos", "body_pos"]
    short = dict(base, q=np.zeros(1).tobytes(), dq=b"", com=b"")
    assert _refusals("state", short) == ["q", "q"]


def _good_and_bad_stamps(send) -> None:
    fields = {"layer": "script", "joints": ["neck_x"], "q": np.array([0.1])}
    for i, stamp in enumerate([0.5, *NON_FINITE, 0.75]):
        payload = msgpack.packb({"kind": "PoseTarget", "seq": i + 1, "stamp": stamp, "source": "a",
                                 **{k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in fields.items()}},
                                use_bin_type=True)
        send(payload)


def test_the_receiving_local_bus_counts_a_non_finite_stamp_as_malformed() -> None:
    hub = Hub()
    hub.local_endpoints |= {"ep:a"}
    a = LocalBus(hub, "a", "ep:a", policies={"targets": "queued"})
    b = LocalBus(hub, "b", None, {"targets": ["ep:a"]}, peers={"a": "ep:a"}, strict_kinds=True)
    try:
        _good_and_bad_stamps(lambda p: a.pub.send_multipart((b"targets", p)))
        got = b.poll(0)
        assert [m["stamp"] for _t, m in got] == [0.5, 0.75]
        st = b.stats["targets"]
        assert st.malformed == 3 and st.received == 2 and st.dropped >= 3  # (the seqs they took: a gap too)
        assert sum("topic 'targets': field 'stamp'" in e for e in b.errors) == 3, b.errors
    finally:
        a.close()
        b.close()


def test_the_receiving_socket_bus_counts_a_non_finite_stamp_as_malformed(short_tmp: Path) -> None:
    ep = f"ipc://{short_tmp}/a.pub"
    pub = Bus("a", ep, policies={"targets": "queued"})
    sub = Bus("s", None, {"targets": [ep]}, peers={"a": ep})
    try:
        assert not pub.wait_subscribers({"targets": 1}, 10)
        _good_and_bad_stamps(lambda p: pub.send_raw("targets", p))
        got: list = []
        for _ in range(200):
            got.extend(sub.poll(50))
            if len(got) >= 2 and sub.stats["targets"].malformed >= 3:
                break
        assert [m["stamp"] for _t, m in got] == [0.5, 0.75]
        st = sub.stats["targets"]
        assert st.malformed == 3 and st.dropped >= 3
        assert sum("field 'stamp'" in e and "not finite" in e for e in sub.errors) == 3, sub.errors
    finally:
        pub.close()
        sub.close()
