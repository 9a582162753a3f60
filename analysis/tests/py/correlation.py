"""Peer for the residual correlation tests: numpy.correlate on the
mean-removed residual e and input u, normalised as fmscope's validate module
documents:

    R(k) = sum_i e[i+k] e[i] / sum e^2,             k = 1..max_lag
    C(k) = sum_i e[i+k] u[i] / sqrt(sum e^2 sum u^2), k = -max_lag..max_lag

Reads {"e": [...], "u": [...], "max_lag": m} on stdin and prints
{"numpy_version", "autocorr", "lags", "crosscorr"} as JSON.
"""
import json
import sys

try:
    import numpy as np
except ImportError as e:
    print(f"missing Python package: {e.name}; run scripts/setup", file=sys.stderr)
    sys.exit(3)

req = json.load(sys.stdin)
e = np.asarray(req["e"], dtype=float)
u = np.asarray(req["u"], dtype=float)
m = int(req["max_lag"])
e = e - e.mean()
u = u - u.mean()
n = len(e)
# 'full' mode: index n-1+k holds sum_i a[i+k] v[i].
ree = np.correlate(e, e, mode="full")
reu = np.correlate(e, u, mode="full")
mid = n - 1
autocorr = ree[mid + 1 : mid + m + 1] / np.dot(e, e)
lags = list(range(-m, m + 1))
crosscorr = reu[mid - m : mid + m + 1] / np.sqrt(np.dot(e, e) * np.dot(u, u))
json.dump(
    {
        "numpy_version": np.__version__,
        "autocorr": autocorr.tolist(),
        "lags": lags,
        "crosscorr": crosscorr.tolist(),
    },
    sys.stdout,
)
