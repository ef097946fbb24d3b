# A 40-hole dense panel (a corner of dense_panel's pattern) for the dense servo scenario.
panel:
  name: dense40
  width_mm: 108
  height_mm: 75
  thickness_mm: 6.0
  holes:
  - id: D0000
    x_mm: 12.0
    y_mm: 12.0
    size: M2
  - id: D0001
    x_mm: 19.57
    y_mm: 12.0
    size: M2
  - id: D0002
    x_mm: 27.44
    y_mm: 12.0
    size: M2
  - id: D0003
    x_mm: 38.35
    y_mm: 12.0
    size: M3.5
  - id: D0004
    x_mm: 49.55
    y_mm: 12.0
    size: M3.5
  - id: D0005
    x_mm: 61.91
    y_mm: 12.0
    size: M3.5
  - id: D0006
    x_mm: 71.4
    y_mm: 12.0
    size: M2
  - id: D0007
    x_mm: 79.67
    y_mm: 12.0
    size: M2
  - id: D0100
    x_mm: 12.0
    y_mm: 23.8
    size: M2.5
  - id: D0101
    x_mm: 21.46
    y_mm: 23.8
    size: M2.5
  - id: D0102
    x_mm: 30.28
    y_mm: 23.8
    size: M2.5
  - id: D0103
    x_mm: 40.73
    y_mm: 23.8
    size: M4
  - id: D0104
    x_mm: 54.6
    y_mm: 23.8
    size: M4
  - id: D0105
    x_mm: 67.22
    y_mm: 23.8
    size: M4
  - id: D0106
    x_mm: 78.46
    y_mm: 23.8
    size: M2.5
  - id: D0107
    x_mm: 86.96
    y_mm: 23.8
    size: M2.5
  - id: D0200
    x_mm: 12.0
    y_mm: 37.7
    size: M3
  - id: D0201
    x_mm: 22.33
    y_mm: 37.7
    size: M3
  - id: D0202
    x_mm: 31.63
    y_mm: 37.7
    size: M3
  - id: D0203
    x_mm: 43.84
    y_mm: 37.7
    size: M5
  - id: D0204
    x_mm: 58.42
    y_mm: 37.7
    size: M5
  - id: D0205
    x_mm: 73.29
    y_mm: 37.7
    size: M5
  - id: D0206
    x_mm: 84.64
    y_mm: 37.7
    size: M3
  - id: D0207
    x_mm: 95.86
    y_mm: 37.7
    size: M3
  - id: D0300
    x_mm: 12.0
    y_mm: 51.0
    size: M3.5
  - id: D0301
    x_mm: 23.2
    y_mm: 51.0
    size: M3.5
  - id: D0302
    x_mm: 34.97
    y_mm: 51.0
    size: M3.5
  - id: D0303
    x_mm: 45.57
    y_mm: 51.0
    size: M2
  - id: D0304
    x_mm: 54.36
    y_mm: 51.0
    size: M2
  - id: D0305
    x_mm: 61.76
    y_mm: 51.0
    size: M2
  - id: D0306
    x_mm: 71.64
    y_mm: 51.0
    size: M3.5
  - id: D0307
    x_mm: 82.85
    y_mm: 51.0
    size: M3.5
  - id: D0400
    x_mm: 12.0
    y_mm: 62.8
    size: M4
  - id: D0401
    x_mm: 26.35
    y_mm: 62.8
    size: M4
  - id: D0402
    x_mm: 39.34
    y_mm: 62.8
    size: M4
  - id: D0403
    x_mm: 50.42
    y_mm: 62.8
    size: M2.5
  - id: D0404
    x_mm: 58.92
    y_mm: 62.8
    size: M2.5
  - id: D0405
    x_mm: 69.21
    y_mm: 62.8
    size: M2.5
  - id: D0406
    x_mm: 80.83
    y_mm: 62.8
    size: M4
  - id: D0407
    x_mm: 94.17
    y_mm: 62.8
    size: M4
