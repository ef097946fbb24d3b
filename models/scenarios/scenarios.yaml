# Named scenarios for `screwcell simulate --scenario NAME`. Each is a cell.scenario.Scenario;
# unset fields keep their defaults (see cell/scenario.py for every field and its meaning).

# The paper's 500 x 200 mm plate with the paper's 10 MP camera, sigma 0.5 mm / 0.1 deg arm
# errors (about 2 mm absolute error), +-3 mm / +-1 deg plate placement, 0.02 mm repeatability.
default:
  panel: paper_plate
  random_seed: 1
  process: fast   # the paper's waits cut (docs/cycle-time.md); `process: paper` is the paper's procedure. With the
                  # attitude probe (servo.attitude: auto, the default) one hole per J6 half turn; `servo: {attitude:
                  # none}` batches the holes per half turn (for an arm known within ~2 mm: docs/attitude.md)

# Same cell with a quarter-resolution camera (916 x 687, 0.07 mm/px): fast tests and sweeps.
fast:
  panel: paper_plate
  camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2142.857, y: 2142.857}, renderer_name: vtk}
  servo: {tolerance_mm: 0.02, accept_mm: 0.03}   # the default's; at 0.025 / 0.04 one population hole reached 0.055 mm (docs/sweep.md)
  random_seed: 1

# The 40-hole dense panel (countersink gaps down to 3 mm).
dense40:
  panel: dense40
  plate: {nominal_xyz_m: [-0.5, 0.054, 0.026]}
  random_seed: 2

# The 160-hole dense panel.
dense_panel:
  panel: dense_panel
  plate: {nominal_xyz_m: [-0.52, 0.1045, 0.026]}
  random_seed: 3

# A perfect arm and placement: isolates the perception and servo errors.
ideal:
  panel: paper_plate
  camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2142.857, y: 2142.857}, renderer_name: vtk}
  arm_errors: {sigma_length_mm: 0.0, sigma_twist_deg: 0.0, sigma_encoder_deg: 0.0, repeatability_mm: 0.0, sigma_tool_mm: 0.0}
  plate: {max_xy_error_mm: 0.0, max_yaw_error_deg: 0.0}
  random_seed: 0

# One of each injected fault, on eight holes of the paper plate (fast camera). Documented outcomes
# (see README "Faults"): missing_screw -> free spin, judged not ok, reversed, hole marked;
# cross_thread -> an offset error at the bit, cross-threading, judged not ok, reversed;
# occluded_hole / missing_hole -> hole not found after a re-centred photo, marked failed;
# already_filled -> rehit, judged not ok; worn_thread -> stripping, judged stripped, reversed;
# dropped_frame -> the frame is retaken (a note); laser_dropout -> the reading is repeated during
# framing (counted in the framing record). tests/test_faults.py checks every one.
faults:
  panel: paper_plate
  camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2142.857, y: 2142.857}, renderer_name: vtk}
  servo: {tolerance_mm: 0.025, accept_mm: 0.04}
  holes: [P205, P204, P305, P304, P203, P302, P202, P303]
  faults:
    - {kind: missing_screw, hole_id: P205}
    - {kind: cross_thread, hole_id: P204}
    - {kind: occluded_hole, hole_id: P305}
    - {kind: missing_hole, hole_id: P304}
    - {kind: already_filled, hole_id: P203}
    - {kind: worn_thread, hole_id: P302}
    - {kind: dropped_frame, index: 26}     # a hole's photo: the attitude reference takes four before the holes
    - {kind: laser_dropout, index: 4}
  random_seed: 1

# The paper's plate lying loose on a steel carrier, no fixture: the screwdriver's torque,
# press force and off-centre landings move it until screws hold it (cell/board.py documents
# every number). Otherwise the default cell. The controller measures the drift with its own
# photos and laser and copes (cell/steps/drift.py); the screw order anchors the board first
# (planning/anchoring.py). Derive variants with base: unfixtured.
unfixtured:
  base: default
  board:
    fixtured: false
    friction: {static: 0.20, kinetic: 0.15}
    press_force_N: 30.0

# The same loose plate with the quarter-resolution camera: tests and quick studies.
unfixtured_fast:
  base: fast
  board:
    fixtured: false
    friction: {static: 0.20, kinetic: 0.15}
    press_force_N: 30.0
