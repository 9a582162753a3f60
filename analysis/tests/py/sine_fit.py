"""Peer for the sine-fit cross-check: numpy.linalg.lstsq (SVD-based) on the
design matrix [1, cos(k w t'), sin(k w t')], t' = t - t[0].

Reads {"t": [...], "x": [...], "freq_hz": f, "harmonics": k} on stdin and
prints amplitudes and phases (model A sin(k w t' + phi)) as JSON.
"""
import json
import sys

try:
    import numpy as np
except ImportError as e:
    print(f"missing Python package: {e.name}; run scripts/setup", file=sys.stderr)
    sys.exit(3)

req = json.load(sys.stdin)
t = np.asarray(req["t"])
x = np.asarray(req["x"])
tp = t - t[0]
w = 2 * np.pi * req["freq_hz"]
cols = [np.ones_like(tp)]
for k in range(1, req["harmonics"] + 1):
    cols += [np.cos(k * w * tp), np.sin(k * w * tp)]
coef, *_ = np.linalg.lstsq(np.column_stack(cols), x, rcond=None)
a, b = coef[1::2], coef[2::2]
json.dump(
    {
        "offset": float(coef[0]),
        "amplitudes": np.hypot(a, b).tolist(),
        "phases_deg": np.degrees(np.arctan2(a, b)).tolist(),
    },
    sys.stdout,
)
