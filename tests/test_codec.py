"""The Python codec against the shared test vectors (the C++ codec passes the same files)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gambol import codec

VECTORS = Path(__file__).resolve().parents[1] / "messages" / "vectors"
NAMES = sorted(p.stem for p in VECTORS.glob("*.msgpack"))


def test_there_are_valid_and_invalid_vectors() -> None:
    metas = [json.loads((VECTORS / f"{n}.json").read_text()) for n in NAMES]
    assert sum(m["valid"] for m in metas) >= 10
    assert sum(not m["valid"] for m in metas) >= 8
    kinds = {m["decoded"]["kind"] for m in metas if m["valid"]}
    assert kinds == set(codec.schema()), "every message kind has a vector"


@pytest.mark.parametrize("name", NAMES)
def test_vector(name: str) -> None:
    meta = json.loads((VECTORS / f"{name}.json").read_text())
    payload = (VECTORS / f"{name}.msgpack").read_bytes()
    if not meta["valid"]:
        with pytest.raises(codec.DecodeError) as err:
            codec.decode(meta["topic"], payload)
        assert err.value.field == meta["error_field"]
        assert meta["topic"] in str(err.value)
        return
    msg = codec.decode(meta["topic"], payload)
    for key, want in meta["decoded"].items():
        got = msg[key]
        if isinstance(got, np.ndarray):
            assert got.dtype == np.float64
            np.testing.assert_array_equal(got, np.asarray(want, dtype=float))
        else:
            assert got == want, key
    if meta["canonical"]:
        fields = {k: v for k, v in msg.items() if k not in codec.HEADER_FIELDS}
        again = codec.encode(msg["kind"], msg["seq"], msg["stamp"], msg["source"], fields)
        assert again == payload


def test_encode_rejects_unknown_kind_and_field() -> None:
    with pytest.raises(codec.EncodeError):
        codec.encode("Nope", 1, 0.0, "x", {})
    with pytest.raises(codec.EncodeError, match="unknown field"):
        codec.encode("Ack", 1, 0.0, "x", {"tick": 1, "bogus": 2})
    with pytest.raises(codec.EncodeError, match="missing required"):
        codec.encode("Ack", 1, 0.0, "x", {})


def test_f64s_round_trip_is_exact() -> None:
    values = np.array([np.pi, -0.0, 1e-300, np.inf, -np.inf, 2.0**-1074])
    out = codec.decode("t", codec.encode("Ping", 5, 1.5, "x", {"n": 1, "data": values}))
    assert out["data"].tobytes() == values.astype("<f8").tobytes()


@pytest.mark.parametrize("fields,words", [
    ({"n": "one"}, "Ping: field 'n': expected an integer, got 'one'"),
    ({"n": "7"}, "Ping: field 'n': expected an integer, got '7'"),      # int() took it for 7
    ({"n": 7.9}, "Ping: field 'n': expected an integer, got 7.9"),      # int() took it for 7
    ({"n": True}, "Ping: field 'n': expected an integer, got True"),    # int() took it for 1
    ({"n": None}, "Ping: field 'n':"),
    ({"n": 1, "data": {1, 2}}, "Ping: field 'data':"),
    ({"n": 2**70}, "Ping: Integer value out of range"),
])
def test_a_value_the_codec_cannot_encode_is_an_encode_error_naming_the_field(fields, words) -> None:
    for encode in (codec.encode, codec.encode_message):
        with pytest.raises(codec.EncodeError, match=words.replace("(", r"\(")):
            encode("Ping", 1, 0.0, "me", fields)


def test_whole_numbers_of_any_integer_kind_still_encode_as_ints() -> None:
    for v in (7, np.int64(7), np.int32(7), 7.0, np.float64(7.0)):
        msg = codec.decode("ping", codec.encode("Ping", 1, 0.0, "me", {"n": v}))
        assert msg["n"] == 7 and type(msg["n"]) is int, v
