"""The balance controller's params are written once (gambol/reactive/balance.params.yaml): the Python
controller reads the schema, the C++ port's params struct is generated from it (cpp/tools/gen_params.py via
gambol_add_params), so `--describe` of both says the same names, types, defaults, ranges and docs."""

from __future__ import annotations

import fnmatch
import json
import subprocess
import tomllib
from pathlib import Path

from test_cpp_balance_support import WAIT, built_balance_binary

from gambol.control import params_from_yaml
from gambol.reactive.balance import BalanceController
from gambol.reactive.base import COMMON_PARAMS

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "gambol" / "reactive" / "balance.params.yaml"


def test_the_python_balance_reads_its_params_from_the_schema() -> None:
    schema = params_from_yaml(SCHEMA)
    assert BalanceController.PARAMS == schema
    assert list(BalanceController.PARAMS) == list(schema), "the schema's order is the declared order"
    # the schema ships with the package (a wheel without it could not import the controller)
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert any(fnmatch.fnmatch(SCHEMA.name, pat) for pat in data.get("gambol.reactive", []))


def test_the_cpp_describe_params_equal_the_schema() -> None:
    out = subprocess.run([str(built_balance_binary()), "--describe"], capture_output=True, text=True,
                         timeout=WAIT)
    assert out.returncode == 0, out.stderr
    cpp = json.loads(out.stdout)["params"]
    schema = params_from_yaml(SCHEMA)
    own = [n for n in cpp if n not in COMMON_PARAMS]
    assert own == list(schema), "the C++ node declares exactly the schema's params, in its order"
    for name, p in schema.items():
        c = cpp[name]
        assert c["type"] == p.type, name
        assert c["default"] == p.default and type(c["default"]) is type(p.default), name
        assert c["doc"] == p.doc, name
        assert (c.get("min"), c.get("max")) == (p.min, p.max), name
        assert c.get("choices") == (list(p.choices) if p.choices else None), name


def test_the_cpp_port_declares_no_param_by_hand() -> None:
    src = (ROOT / "cpp" / "nodes" / "balance" / "balance.cpp").read_text()
    assert 'param("' not in src, "balance params are declared in balance.params.yaml, not in C++"
    assert '#include "balance_params.hpp"' in src
    cmake = (ROOT / "cpp" / "nodes" / "balance" / "node.cmake").read_text()
    assert "gambol_add_params(" in cmake and "gambol/reactive/balance.params.yaml" in cmake
