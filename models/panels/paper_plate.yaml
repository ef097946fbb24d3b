# The paper's 500 x 200 mm aluminium test plate: 30 threaded holes M2-M5, uniformly distributed
# (10 columns at 50 mm, rows at y = 40/100/160 mm). Coordinates in the workpiece frame {F}.
panel:
  name: paper_plate
  width_mm: 500.0
  height_mm: 200.0
  thickness_mm: 8.0
  holes:
  - id: P100
    x_mm: 25.0
    y_mm: 40.0
    size: M2
  - id: P101
    x_mm: 75.0
    y_mm: 40.0
    size: M2.5
  - id: P102
    x_mm: 125.0
    y_mm: 40.0
    size: M3
  - id: P103
    x_mm: 175.0
    y_mm: 40.0
    size: M3.5
  - id: P104
    x_mm: 225.0
    y_mm: 40.0
    size: M4
  - id: P105
    x_mm: 275.0
    y_mm: 40.0
    size: M5
  - id: P106
    x_mm: 325.0
    y_mm: 40.0
    size: M2
  - id: P107
    x_mm: 375.0
    y_mm: 40.0
    size: M2.5
  - id: P108
    x_mm: 425.0
    y_mm: 40.0
    size: M3
  - id: P109
    x_mm: 475.0
    y_mm: 40.0
    size: M3.5
  - id: P200
    x_mm: 25.0
    y_mm: 100.0
    size: M3
  - id: P201
    x_mm: 75.0
    y_mm: 100.0
    size: M3.5
  - id: P202
    x_mm: 125.0
    y_mm: 100.0
    size: M4
  - id: P203
    x_mm: 175.0
    y_mm: 100.0
    size: M5
  - id: P204
    x_mm: 225.0
    y_mm: 100.0
    size: M2
  - id: P205
    x_mm: 275.0
    y_mm: 100.0
    size: M2.5
  - id: P206
    x_mm: 325.0
    y_mm: 100.0
    size: M3
  - id: P207
    x_mm: 375.0
    y_mm: 100.0
    size: M3.5
  - id: P208
    x_mm: 425.0
    y_mm: 100.0
    size: M4
  - id: P209
    x_mm: 475.0
    y_mm: 100.0
    size: M5
  - id: P300
    x_mm: 25.0
    y_mm: 160.0
    size: M4
  - id: P301
    x_mm: 75.0
    y_mm: 160.0
    size: M5
  - id: P302
    x_mm: 125.0
    y_mm: 160.0
    size: M2
  - id: P303
    x_mm: 175.0
    y_mm: 160.0
    size: M2.5
  - id: P304
    x_mm: 225.0
    y_mm: 160.0
    size: M3
  - id: P305
    x_mm: 275.0
    y_mm: 160.0
    size: M3.5
  - id: P306
    x_mm: 325.0
    y_mm: 160.0
    size: M4
  - id: P307
    x_mm: 375.0
    y_mm: 160.0
    size: M5
  - id: P308
    x_mm: 425.0
    y_mm: 160.0
    size: M2
  - id: P309
    x_mm: 475.0
    y_mm: 160.0
    size: M2.5
