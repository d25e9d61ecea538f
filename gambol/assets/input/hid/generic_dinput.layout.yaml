# A generic DirectInput-style USB gamepad (the cheap "USB Gamepad" kind: HID usage X, Y, Z, Rz, a
# hat switch and 12 buttons). Many such pads use this 8-byte report without a report id; check
# yours with `hid.device().get_report_descriptor()` and adjust offsets and masks:
#   bytes 0-3   X (left x), Y (left y), Z (right x), Rz (right y): 0..255, centre 0x80, y down
#   byte 4      low nibble: hat (0 = up, clockwise .. 7 = up-left, 0x0f = centred);
#               high nibble: buttons 1-4 (0x10 = 1, 0x20 = 2, 0x40 = 3, 0x80 = 4)
#   byte 5      buttons 5-12 (0x01 = 5 .. 0x80 = 12)
#   bytes 6-7   analog triggers (0..255; 0 = released)
# Button numbers are printed on such pads; this file gives them SDL's positional names.
name: Generic DirectInput gamepad (raw HID)
# Ids of pads often sold with this layout; not verified on hardware here: check yours. (SDL maps
# these ids itself; the HID backend leaves any pad alone that SDL has open.)
match:
  - {vendor_id: 0x0079, product_id: 0x0006}   # DragonRise "Generic USB Joystick"
  - {vendor_id: 0x0810, product_id: 0x0001}   # "USB Gamepad" twin adapters
length: 8
axes:
  leftx: {offset: 0, type: u8, min: 0, max: 255, center: 128}
  lefty: {offset: 1, type: u8, min: 0, max: 255, center: 128}
  rightx: {offset: 2, type: u8, min: 0, max: 255, center: 128}
  righty: {offset: 3, type: u8, min: 0, max: 255, center: 128}
  lefttrigger: {offset: 6, type: u8, min: 0, max: 255}
  righttrigger: {offset: 7, type: u8, min: 0, max: 255}
buttons:
  y: {offset: 4, mask: 0x10}               # 1 (top)
  b: {offset: 4, mask: 0x20}               # 2 (right)
  a: {offset: 4, mask: 0x40}               # 3 (bottom)
  x: {offset: 4, mask: 0x80}               # 4 (left)
  leftshoulder: {offset: 5, mask: 0x01}    # 5
  rightshoulder: {offset: 5, mask: 0x02}   # 6
  button6: {offset: 5, mask: 0x04}         # 7 (L2 click)
  button7: {offset: 5, mask: 0x08}         # 8 (R2 click)
  back: {offset: 5, mask: 0x10}            # 9 (select)
  start: {offset: 5, mask: 0x20}           # 10
  leftstick: {offset: 5, mask: 0x40}       # 11
  rightstick: {offset: 5, mask: 0x80}      # 12
hats:
  - {offset: 4, mask: 0x0f, dpad: true}
