"""Peer for the spectral cross-check: scipy.signal.welch, csd and coherence
with their default window (Hann), detrend ('constant') and scaling ('density').

Reads {"x": [...], "y": [...], "fs": f, "nperseg": n, "noverlap": n} on stdin
(or, with a file path argument, little-endian float64 x then y from that file
and the parameters from stdin) and prints the spectra as JSON.
"""
import json
import sys
import time

try:
    import numpy as np
    from scipy import signal
    import scipy
except ImportError as e:
    print(f"missing Python package: {e.name}; run scripts/setup", file=sys.stderr)
    sys.exit(3)

req = json.load(sys.stdin)
if len(sys.argv) > 1:
    data = np.fromfile(sys.argv[1], dtype="<f8")
    x, y = data[: len(data) // 2], data[len(data) // 2 :]
else:
    x, y = np.asarray(req["x"]), np.asarray(req["y"])
kw = dict(fs=req["fs"], nperseg=req["nperseg"], noverlap=req["noverlap"])
t0 = time.perf_counter()
f, pxx = signal.welch(x, **kw)
_, pyy = signal.welch(y, **kw)
_, pxy = signal.csd(x, y, **kw)
_, coh = signal.coherence(x, y, **kw)
h1 = pxy / pxx
elapsed = time.perf_counter() - t0
out = {
    "scipy_version": scipy.__version__,
    "elapsed_s": elapsed,
    "f": f.tolist(),
    "pxx": pxx.tolist(),
    "pyy": pyy.tolist(),
    "pxy_re": pxy.real.tolist(),
    "pxy_im": pxy.imag.tolist(),
    "coh": coh.tolist(),
    "h1_gain": np.abs(h1).tolist(),
    "h1_phase_deg": np.degrees(np.angle(h1)).tolist(),
}
json.dump(out, sys.stdout)
