"""The default simulated axis (pressure_rate, orifice law, no other effect,
noise-free sensors) written in Python/NumPy: the peer that the plant's
benchmark measures in the same run. It follows plant/src exactly (limiter,
2nd-order Butterworth rate estimate, P-P-P compensators, spool dynamics,
orifice flow with its laminar region, actuator, rigid load, RK4 with the
same sub-steps), so the two traces can be compared sample by sample.

Usage: python3 axis_numpy.py DURATION_S  -> one JSON line on stdout:
{"sim_s": ..., "wall_s": ..., "final_pos_deg": ..., "pos_deg": [every 40th sample]}
"""
import json
import math
import sys
import time

import numpy as np

BAR = 1e5
DEG = math.pi / 180.0
FS = 4000.0
SUB = 2
H = 1.0 / FS / SUB
PS = 210.0 * BAR
KV = 40.0 / 60000.0 / math.sqrt(70.0 * BAR)
WV = 2 * math.pi * 200.0
ZV = 0.7
KC = 2e-12
P_LAM = 1.0 * BAR
DM = 1e-4
C4 = 4 * 1.2e9 / 1.5e-4
J = 1.0
B = 30.0
KP, KR, KPP = 400.0, 0.5, 0.015
DRIVE_LIM = 10.0
V_MAX, A_MAX, P_MAX = 500.0, 60000.0, 170.0


def butter(fc, fs):
    k = math.tan(math.pi * fc / fs)
    q = 1 / math.sqrt(2)
    n = 1 / (1 + k / q + k * k)
    b0 = k * k * n
    return np.array([b0, 2 * b0, b0]), np.array([2 * (k * k - 1) * n, (1 - k / q + k * k) * n])


def deriv(s, u):
    x, xd, pl, th, w = s
    drop = PS - math.copysign(1.0, x) * pl if x != 0 else PS
    root = math.copysign(math.sqrt(abs(drop)), drop) if abs(drop) >= P_LAM else drop / math.sqrt(P_LAM)
    q = KV * x * root - KC * pl
    return np.array([
        xd,
        WV * WV * (u - x) - 2 * ZV * WV * xd,
        C4 * (q - DM * w),
        w,
        (DM * pl - B * w) / J,
    ])


def main():
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    n = int(round(duration * FS)) + 1
    b, a = butter(250.0, FS)
    z = np.zeros(2)
    s = np.zeros(5)
    cmd_p = cmd_v = 0.0
    prev = None
    pos_out = np.empty(n)
    start = time.perf_counter()
    dt = 1.0 / FS
    for k in range(n):
        t = k / FS
        demand = 1.0 if t >= 0.1 else 0.0  # "step 1"
        # limiter
        target = max(-P_MAX, min(P_MAX, demand))
        e = target - (cmd_p + 0.5 * cmd_v * dt)
        corr = math.copysign(min(abs(e) / dt, math.sqrt(2 * 0.95 * A_MAX * abs(e))), e)
        v_des = max(-V_MAX, min(V_MAX, corr))
        acc = max(-A_MAX, min(A_MAX, (v_des - cmd_v) / dt))
        v_new = cmd_v + acc * dt
        cmd_p += 0.5 * (cmd_v + v_new) * dt
        cmd_v = v_new
        # sensors (noise-free) and controller
        pos = s[3] / DEG
        dp = s[2] / BAR
        raw = 0.0 if prev is None else (pos - prev) / dt
        prev = pos
        vel = b[0] * raw + z[0]
        z[0] = b[1] * raw - a[0] * vel + z[1]
        z[1] = b[2] * raw - a[1] * vel
        pd = KR * (KP * (cmd_p - pos) - vel)
        drive = max(-DRIVE_LIM, min(DRIVE_LIM, KPP * (pd - dp)))
        pos_out[k] = pos
        u = drive / DRIVE_LIM
        for _ in range(SUB):
            k1 = deriv(s, u)
            k2 = deriv(s + 0.5 * H * k1, u)
            k3 = deriv(s + 0.5 * H * k2, u)
            k4 = deriv(s + H * k3, u)
            s = s + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if abs(s[0]) > 1:
                s[0] = max(-1.0, min(1.0, s[0]))
                s[1] = 0.0
    wall = time.perf_counter() - start
    print(json.dumps({
        "sim_s": (n - 1) / FS,
        "wall_s": wall,
        "final_pos_deg": float(pos_out[-1]),
        "pos_deg": pos_out[::40].tolist(),
    }))


if __name__ == "__main__":
    main()
