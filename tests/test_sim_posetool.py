"""`gambol pose` functions: joints, show, check, IK into a pose file, PNG snapshot; and the step benchmark."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from gambol.sim import posetool
from gambol.sim.poses import PoseLibrary
from gambol.sim.world import World


def _run(argv: list[str], capsys) -> tuple[int, str]:
    parser = argparse.ArgumentParser()
    posetool.add_arguments(parser)
    code = posetool.run(parser.parse_args(argv))
    return code, capsys.readouterr().out


def test_joints_and_show(capsys) -> None:
    code, out = _run(["--json", "joints"], capsys)
    rows = json.loads(out)
    assert code == 0 and len(rows) == 25
    knee = next(r for r in rows if r["name"] == "right_knee")
    assert knee["lo_deg"] == pytest.approx(0.0) and knee["hi_deg"] == pytest.approx(150.0)
    assert knee["limb"] == "right_leg" and knee["torque"] == 400.0
    code, out = _run(["show", "Punch"], capsys)
    assert code == 0 and "right_shoulder_y" in out and "88.00" in out


def test_check_reports_static_balance(capsys) -> None:
    code, out = _run(["--json", "check", "Stand", "Kick"], capsys)
    rows = {r["name"]: r for r in json.loads(out)["poses"]}
    assert rows["Stand"]["margin_m"] > 0.03          # COM well inside both feet
    assert rows["Kick"]["margin_m"] < 0              # one foot in the air: needs balance control


def test_ik_writes_a_loadable_pose_that_reaches(tmp_path: Path, capsys) -> None:
    out = tmp_path / "Grab.yaml"
    target = [0.4, -0.25, 1.2]
    code, text = _run(["ik", "Grab", "--effector", "right_hand", "--target", *map(str, target), "--out", str(out)],
                      capsys)
    assert code == 0 and out.is_file() and "reached" in text
    w = World("flat", settle=0.0)
    lib = PoseLibrary(w.joint_names, w.joints.lo, w.joints.hi, w.mirror).load_files([out])
    pose = lib.get("Grab")
    posetool.place_static(w, pose.as_dict())
    assert np.linalg.norm(w.site_position("right_hand_site") - target) < 0.01
    code, _ = _run(["ik", "Grab", "--effector", "right_hand", "--target", "0", "0", "1", "--out", str(out)], capsys)
    assert code == 2                                  # no silent overwrite


def test_snapshot_png(tmp_path: Path) -> None:
    import mujoco
    tiny = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='.1'/></worldbody></mujoco>")
    try:
        with posetool._headless_gl(), mujoco.Renderer(tiny, 8, 8):
            pass
    except Exception as exc:  # no GL at all on this machine: say so rather than pass silently
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    out = tmp_path / "armsup.png"
    posetool.render_pose("ArmsUp", out, width=160, height=120)
    import imageio.v3 as iio
    img = iio.imread(out)
    assert img.shape == (120, 160, 3)
    assert img.std() > 5                             # not a blank frame


def test_step_benchmark_reports_ratio() -> None:
    from gambol.benches.sim_step import measure_step_ratio

    result = measure_step_ratio(seconds=0.2, repeats=1)
    assert {"step_us", "bare_step_us", "step_ratio"} <= set(result)
    assert result["bare_step_us"] > 0
    # loose bound for a shared 2-core machine; the documented figure is measured with more time
    assert result["step_ratio"] < 2.0
