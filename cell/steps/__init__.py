"""The paper's steps, one module each, on one base (``cell.steps.base``).

framing (2.2.1), nine_point (2.2.2), offset (the offset move's calibration), positioning
(approximate and precise visual servoing) and screwing (feeding, offset move, tightening).
Each step imports only the base, never another step; ``cell.program`` composes them.
"""
