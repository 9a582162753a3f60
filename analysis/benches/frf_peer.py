"""Peer of the FRF benchmark (analysis/benches/frf.rs): scipy.signal's Welch
H1 = Pxy / Pxx (csd and welch with their defaults: Hann window, 'constant'
detrend, 'density' scaling) on the same samples as fmscope.

Reads {"fs": f, "nperseg": n, "noverlap": n, "repeats": r} on stdin and
little-endian float64 u then y from the file named by the first argument;
prints {"scipy_version", "elapsed_s" (median of the repeats, timed inside
Python), "f", "gain", "phase_deg"} as JSON.
"""
import json
import statistics
import sys
import time

try:
    import numpy as np
    import scipy
    from scipy import signal
except ImportError as e:
    print(f"missing Python package: {e.name}; run scripts/setup", file=sys.stderr)
    sys.exit(3)

req = json.load(sys.stdin)
data = np.fromfile(sys.argv[1], dtype="<f8")
u, y = data[: len(data) // 2], data[len(data) // 2 :]
kw = dict(fs=req["fs"], nperseg=req["nperseg"], noverlap=req["noverlap"])
times = []
for _ in range(req.get("repeats", 5)):
    t0 = time.perf_counter()
    f, puu = signal.welch(u, **kw)
    _, puy = signal.csd(u, y, **kw)
    h1 = puy / puu
    times.append(time.perf_counter() - t0)
json.dump(
    {
        "scipy_version": scipy.__version__,
        "elapsed_s": statistics.median(times),
        "f": f.tolist(),
        "gain": np.abs(h1).tolist(),
        "phase_deg": np.degrees(np.angle(h1)).tolist(),
    },
    sys.stdout,
)
