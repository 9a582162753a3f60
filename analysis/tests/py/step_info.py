"""Peer for the step-metric cross-check: python-control's step_info.

Reads {"cases": [{"t": [...], "y": [...], "yfinal": f, "threshold": f}]} on
stdin (responses start from 0 at t[0] = 0) and prints a JSON list with
RiseTime, SettlingTime and Overshoot for each case.
"""
import json
import sys

try:
    import numpy as np
    import control
except ImportError as e:  # the Rust test turns this into a failure
    print(f"missing Python package: {e.name}; run scripts/setup", file=sys.stderr)
    sys.exit(3)

req = json.load(sys.stdin)
out = []
for c in req["cases"]:
    info = control.step_info(
        np.asarray(c["y"]),
        T=np.asarray(c["t"]),
        yfinal=c["yfinal"],
        SettlingTimeThreshold=c["threshold"],
    )
    out.append({k: float(info[k]) for k in ("RiseTime", "SettlingTime", "Overshoot")})
json.dump({"control_version": control.__version__, "results": out}, sys.stdout)
