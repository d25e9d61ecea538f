"""Raw HID: report parsing on recorded report bytes, garbage counting, the backend with the real
hidapi (no devices here) and with a scripted stand-in for hidapi's device object."""

from __future__ import annotations

import os
import textwrap

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol import yamlio  # noqa: E402
from gambol.input import InputSource  # noqa: E402
from gambol.input.hid_backend import (  # noqa: E402
    HID_DIR,
    HidBackend,
    HidLayoutError,
    HidReportParser,
    load_hid_layout,
)

REPORTS = {r["name"] + "@" + r["layout"]: bytes.fromhex(r["hex"])
           for r in yamlio.plain(yamlio.load(HID_DIR / "recorded_reports.yaml"))["reports"]}
DS4 = "ds4_usb.layout.yaml"
GENERIC = "generic_dinput.layout.yaml"


def parsed(layout_file: str, name: str) -> dict:
    lay = load_hid_layout(HID_DIR / layout_file)
    p = HidReportParser(lay).parse(REPORTS[f"{name}@{layout_file}"])
    assert p is not None
    out = dict(zip(lay.axis_names, p.axes, strict=True))
    out.update(zip(lay.button_names, p.buttons, strict=True))
    out["hats"] = p.hats
    return out


def pressed(values: dict) -> set[str]:
    return {k for k, v in values.items() if k != "hats" and isinstance(v, int) and v}


def test_ds4_neutral_report():
    v = parsed(DS4, "neutral")
    assert pressed(v) == set()
    assert [v[a] for a in ("leftx", "lefty", "rightx", "righty")] == [0.0, 0.0, 0.0, 0.0]  # 0x80 = centre
    assert v["lefttrigger"] == 0.0 and v["righttrigger"] == 0.0 and v["hats"] == [(0, 0)]


def test_ds4_buttons_sticks_triggers_hat():
    v = parsed(DS4, "cross_l1_dpright_leftstick_upright")
    assert pressed(v) == {"a", "leftshoulder", "dpright"}  # cross, L1, hat 2 = right
    assert v["leftx"] == 1.0 and v["lefty"] == -1.0  # 0xff full right, 0x00 full up (SDL: up = -1)
    assert v["lefttrigger"] == 1.0 and v["righttrigger"] == pytest.approx(128 / 255)
    assert v["hats"] == [(1, 0)]
    v = parsed(DS4, "triangle_options_ps_rightstick_downleft")
    assert pressed(v) == {"y", "start", "guide", "dpdown", "dpleft"}  # hat 5 = down-left
    assert v["rightx"] == -1.0 and v["righty"] == 1.0 and v["hats"] == [(-1, -1)]
    v = parsed(DS4, "square_circle_r3_share_half_left")
    assert pressed(v) == {"x", "b", "rightstick", "back", "dpup"}
    assert v["leftx"] == pytest.approx((0x40 - 128) / 128)  # -0.5


def test_generic_dinput_reports():
    v = parsed(GENERIC, "neutral")
    assert pressed(v) == set() and v["hats"] == [(0, 0)] and v["leftx"] == 0.0
    v = parsed(GENERIC, "b3_start_hatup_x0_rt")
    assert pressed(v) == {"a", "start", "dpup"}
    assert v["leftx"] == -1.0 and v["righttrigger"] == 1.0 and v["hats"] == [(0, 1)]
    v = parsed(GENERIC, "b1_b5_hatleft_rz_max")
    assert pressed(v) == {"y", "leftshoulder", "dpleft"} and v["righty"] == 1.0


def test_garbage_reports_are_counted_not_raised():
    ds4 = HidReportParser(load_hid_layout(HID_DIR / DS4))
    for name in ("garbage_short", "garbage_bluetooth_id", "garbage_wrong_id", "neutral"):
        result = ds4.parse(REPORTS[f"{name}@{DS4}"])
        assert (result is None) == name.startswith("garbage")
    assert ds4.rejected == {"length": 2, "report_id": 1} and ds4.accepted == 1
    gen = HidReportParser(load_hid_layout(HID_DIR / GENERIC))
    assert gen.parse(REPORTS[f"garbage_long@{GENERIC}"]) is None
    assert gen.parse(REPORTS[f"garbage_short@{GENERIC}"]) is None
    assert gen.parse(b"") is None
    assert gen.garbage == 3


def test_layout_errors_name_file_and_line(tmp_path):
    p = tmp_path / "bad.layout.yaml"
    p.write_text(textwrap.dedent("""\
        name: bad
        length: 8
        axes:
          leftx: {offset: 0}
          wobble: {offset: 1}
        """))
    with pytest.raises(HidLayoutError, match=rf"^{p}:5: unknown axis name 'wobble'"):
        load_hid_layout(p)
    p.write_text("name: bad\nlength: 4\nbuttons:\n  a: {offset: 9, mask: 1}\n")
    with pytest.raises(HidLayoutError, match=rf"^{p}:2: fields reach byte 9 but length is 4"):
        load_hid_layout(p)
    p.write_text("name: bad\nbuttons:\n  a: {offset: 0}\n")
    with pytest.raises(HidLayoutError, match=rf"^{p}:3: mask is required"):
        load_hid_layout(p)


def test_real_hidapi_without_devices_is_an_event_and_polling_continues(tmp_path):
    import hid

    assert hid.enumerate() == []  # this machine has no HID devices; the test relies on it
    lay = tmp_path / "missing.layout.yaml"
    lay.write_text("name: missing pad\npaths: [/dev/hidraw-gambol-missing]\nlength: 2\n"
                   "buttons:\n  a: {offset: 0, mask: 1}\n")
    backend = HidBackend([load_hid_layout(HID_DIR / DS4)], scan_period=1.0)
    events: list[dict] = []
    assert backend.update(0.0, events) == []
    assert [e["what"] for e in events] == ["no_device"]
    events.clear()
    for k in range(1, 30):  # keeps polling: no repeated event, no exception
        assert backend.update(k * 0.1, events) == []
    assert events == []
    missing = HidBackend([load_hid_layout(lay)], scan_period=1.0)
    events = []
    missing.update(0.0, events)  # open_path on a missing device raises OSError inside: an event
    assert [e["what"] for e in events] == ["open_failed"] and events[0]["path"] == "/dev/hidraw-gambol-missing"
    events.clear()
    missing.update(1.5, events)  # retried at the scan rate, the same failure is not repeated
    assert events == []


class FakeDevice:
    """Stands in for hidapi's device object: plays a list of reports, then can be 'unplugged'."""

    reports: list[bytes] = []
    unplugged = False

    def open_path(self, path):
        if FakeDevice.unplugged:
            raise OSError("open failed")

    def set_nonblocking(self, flag):
        pass

    def read(self, size):
        if FakeDevice.unplugged:
            raise OSError("read error")
        return list(FakeDevice.reports.pop(0)) if FakeDevice.reports else []

    def close(self):
        pass


class FakeHid:
    devices: list[dict] = []

    @staticmethod
    def enumerate():
        return list(FakeHid.devices)

    device = FakeDevice


def test_hid_pad_through_input_source_with_garbage_and_unplug():
    FakeHid.devices = [{"path": b"fake0", "vendor_id": 0x054C, "product_id": 0x05C4,
                        "product_string": "Wireless Controller", "serial_number": "s1"}]
    FakeDevice.unplugged = False
    FakeDevice.reports = [REPORTS[f"neutral@{DS4}"]]
    src = InputSource(backends=("hid",), hid_module=FakeHid, hid_scan_period=0.5, raw_period=0)
    try:
        raw, actions, events = src.poll(0.0)
        assert [e["data"]["what"] for e in events] == ["connected"]
        assert events[0]["data"]["backend"] == "hid" and raw[0]["connected"] is True
        FakeDevice.reports = [REPORTS[f"garbage_bluetooth_id@{DS4}"],
                              REPORTS[f"cross_l1_dpright_leftstick_upright@{DS4}"]]
        raw, actions, events = src.poll(0.01)
        names = sorted(a["name"] for a in actions)
        assert names == ["push", "select_pose", "steer"]  # a, dpright, left stick (default mapping)
        assert src.stats()["hid_garbage"] == 1
        assert [e["data"]["what"] for e in events] == ["hid_garbage"]
        FakeDevice.unplugged = True
        raw, actions, events = src.poll(0.02)
        assert [e["data"]["what"] for e in events] == ["disconnected"]
        assert raw[0]["connected"] is False and not any(raw[0]["buttons"])
        assert [(a["name"], a["value"]) for a in actions] == [("steer", 0.0)]
        FakeDevice.unplugged = False
        FakeDevice.reports = []
        _, _, events = src.poll(0.6)  # next scan finds it again: same device id
        assert [(e["data"]["what"], e["data"]["device_id"], e["data"]["reconnect"]) for e in events] == [
            ("connected", 0, True)]
    finally:
        src.close()


def test_hid_pad_that_sdl_takes_over_is_released():
    FakeHid.devices = [{"path": b"fake1", "vendor_id": 0x054C, "product_id": 0x09CC}]
    FakeDevice.unplugged = False
    FakeDevice.reports = []
    backend = HidBackend([load_hid_layout(HID_DIR / DS4)], scan_period=10.0, hid_module=FakeHid)
    events: list[dict] = []
    assert [w for w, _ in backend.update(0.0, events)] == ["connected"]
    backend.skip = {(0x054C, 0x09CC)}  # the SDL backend now has this pad open
    changes = backend.update(0.01, events)
    assert [w for w, _ in changes] == ["disconnected"] and [e["what"] for e in events] == ["handed_to_sdl"]
    assert backend.states == []
