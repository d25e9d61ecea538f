# Input reports made byte by byte from the documented layouts in ds4_usb.layout.yaml and
# generic_dinput.layout.yaml (no hardware here): what hidapi's read() would return. The expected
# values are written out independently in tests/test_input_hid.py.
reports:
  - name: neutral
    layout: ds4_usb.layout.yaml
    doc: "sticks centred (0x80), hat centred (8), nothing pressed"
    hex: "01 80 80 80 80 08 00 04 00 00 00 01 1b 03 00 f9 ff 0c 00 fa 00 a4 1f f8 f8 00 00 00 00 00 1b 00 00 80 00 00 00 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
  - name: cross_l1_dpright_leftstick_upright
    layout: ds4_usb.layout.yaml
    doc: "cross + L1, hat 2 (right), left stick x 0xff y 0x00, L2 0xff, R2 0x80"
    hex: "01 ff 00 80 80 22 01 08 ff 80 50 02 1b 03 00 f9 ff 0c 00 fa 00 a4 1f f8 f8 00 00 00 00 00 1b 00 00 80 00 00 00 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
  - name: triangle_options_ps_rightstick_downleft
    layout: ds4_usb.layout.yaml
    doc: "triangle + options + PS, hat 5 (down-left), right stick x 0x00 y 0xff"
    hex: "01 80 80 00 ff 85 20 0d 00 00 a0 03 1b 03 00 f9 ff 0c 00 fa 00 a4 1f f8 f8 00 00 00 00 00 1b 00 00 80 00 00 00 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
  - name: square_circle_r3_share_half_left
    layout: ds4_usb.layout.yaml
    doc: "square + circle + R3 + share, left stick x 0x40 (about -0.5), hat 0 (up)"
    hex: "01 40 80 80 80 50 90 10 00 00 f0 04 1b 03 00 f9 ff 0c 00 fa 00 a4 1f f8 f8 00 00 00 00 00 1b 00 00 80 00 00 00 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
  - name: garbage_short
    layout: ds4_usb.layout.yaml
    doc: "a truncated report: 10 bytes"
    hex: "01 80 80 80 80 08 00 14 00 00"
  - name: garbage_bluetooth_id
    layout: ds4_usb.layout.yaml
    doc: "a Bluetooth-mode report (id 0x11, 78 bytes): wrong id and length"
    hex: "11 80 80 80 80 08 00 00 00 00 00 00 1b 03 00 f9 ff 0c 00 fa 00 a4 1f f8 f8 00 00 00 00 00 1b 00 00 80 00 00 00 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
  - name: garbage_wrong_id
    layout: ds4_usb.layout.yaml
    doc: "64 bytes but report id 0x05 (an output report echoed back)"
    hex: "05 80 80 80 80 08 00 18 00 00 00 00 1b 03 00 f9 ff 0c 00 fa 00 a4 1f f8 f8 00 00 00 00 00 1b 00 00 80 00 00 00 80 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00"
  - name: neutral
    layout: generic_dinput.layout.yaml
    doc: "axes centred, hat centred (0x0f), nothing pressed"
    hex: "80 80 80 80 0f 00 00 00"
  - name: b3_start_hatup_x0_rt
    layout: generic_dinput.layout.yaml
    doc: "button 3 (a) + button 10 (start), hat 0 (up), X = 0, right trigger 0xff"
    hex: "00 80 80 80 40 20 00 ff"
  - name: b1_b5_hatleft_rz_max
    layout: generic_dinput.layout.yaml
    doc: "button 1 (y) + button 5 (L1), hat 6 (left), Rz = 0xff"
    hex: "80 80 80 ff 16 01 00 00"
  - name: garbage_long
    layout: generic_dinput.layout.yaml
    doc: "9 bytes"
    hex: "80 80 80 80 80 80 80 80 80"
  - name: garbage_short
    layout: generic_dinput.layout.yaml
    doc: "7 bytes"
    hex: "80 80 80 80 80 80 80"
