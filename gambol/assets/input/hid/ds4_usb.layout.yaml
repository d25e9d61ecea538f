# Sony DualShock 4 over USB, input report 0x01 (64 bytes including the report id), as documented
# for the Linux hid-sony / hid-playstation drivers:
#   byte 0      report id 0x01
#   bytes 1-4   left x, left y, right x, right y (0..255, centre 0x80, y down)
#   byte 5      low nibble: hat (0 = up, clockwise .. 7 = up-left, 8 = centred);
#               high nibble: 0x10 square, 0x20 cross, 0x40 circle, 0x80 triangle
#   byte 6      0x01 L1, 0x02 R1, 0x04 L2 (digital), 0x08 R2 (digital), 0x10 share, 0x20 options,
#               0x40 L3, 0x80 R3
#   byte 7      0x01 PS, 0x02 touchpad click, bits 2-7 a report counter
#   bytes 8-9   L2, R2 analog (0..255)
#   bytes 10-11 timestamp; 13-18 gyro, 19-24 accelerometer (s16le); 30 battery; 33+ touch points
# SDL maps a DS4 by itself (its HIDAPI driver): this layout is for when SDL cannot (no hidraw
# driver in SDL, a clone with odd ids) and as the reference for the parser tests.
name: DualShock 4 (USB, raw HID)
match:
  - {vendor_id: 0x054c, product_id: 0x05c4}   # DS4 v1
  - {vendor_id: 0x054c, product_id: 0x09cc}   # DS4 v2
report_id: 0x01
length: 64
axes:
  leftx: {offset: 1, type: u8, min: 0, max: 255, center: 128}
  lefty: {offset: 2, type: u8, min: 0, max: 255, center: 128}
  rightx: {offset: 3, type: u8, min: 0, max: 255, center: 128}
  righty: {offset: 4, type: u8, min: 0, max: 255, center: 128}
  lefttrigger: {offset: 8, type: u8, min: 0, max: 255}
  righttrigger: {offset: 9, type: u8, min: 0, max: 255}
buttons:
  x: {offset: 5, mask: 0x10}              # square (left)
  a: {offset: 5, mask: 0x20}              # cross (bottom)
  b: {offset: 5, mask: 0x40}              # circle (right)
  y: {offset: 5, mask: 0x80}              # triangle (top)
  leftshoulder: {offset: 6, mask: 0x01}
  rightshoulder: {offset: 6, mask: 0x02}
  back: {offset: 6, mask: 0x10}           # share
  start: {offset: 6, mask: 0x20}          # options
  leftstick: {offset: 6, mask: 0x40}
  rightstick: {offset: 6, mask: 0x80}
  guide: {offset: 7, mask: 0x01}          # PS
  touchpad: {offset: 7, mask: 0x02}
hats:
  - {offset: 5, mask: 0x0f, dpad: true}   # also reported as dpup/dpdown/dpleft/dpright
