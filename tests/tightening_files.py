"""Small synthetic tightening runs written as files, for the reader and teaching tests: a
rundown at 0.05 Nm to 1500 deg, then a linear rise to 1.4 Nm at 1800 deg."""
import json

import numpy as np

ANG = np.linspace(0.0, 1800.0, 121)
TQ = np.where(ANG < 1500, 0.05, 0.05 + (ANG - 1500) / 300 * 1.35)


def _csv(path, angle=ANG, torque=TQ, header="angle_deg,torque_Nm", extra=None):
    rows = [header]
    for i, (a, t) in enumerate(zip(angle, torque)):
        rows.append(f"{a:g},{t:g}" + ("" if extra is None else f",{extra[i]:g}"))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(rows) + "\n")
    return path


def _cs351(path, result="OK", peak=1.4):
    a = ANG.tolist()
    t = (TQ * peak / 1.4).tolist()
    doc = {"format": "channel", "result": result, "torque unit": "Nm",
           "tightening steps": [{"name": "run", "graph": {"angle values": a, "torque values": t}}]}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path
