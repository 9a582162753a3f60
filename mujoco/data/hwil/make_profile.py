#!/usr/bin/env python3
"""Writes boost_turn_terminal.csv: a missile's body rates for the gimbal's
HWIL run (fmscope simulate --gimbal G.toml --test "hwil FILE").

Made up for fmscope (not measured on any airframe): four phases of a
short-range missile's flight, each rate switched on and off with
raised-cosine edges so the angles, rates and accelerations are smooth.
  0.0-0.6 s  boost: a roll-rate oscillation from the motor's roll torque,
             p = 30 deg/s at 2 Hz; no pitch or yaw.
  0.6-1.6 s  pitch-over turn: q a 60 deg/s bump (about 30 deg of pitch),
             with a 15 deg/s yaw bump beside it.
  1.6-2.4 s  midcourse roll: p a 180 deg/s bump (about 72 deg of roll).
  2.4-4.0 s  terminal manoeuvre: a corkscrew weave, q and r 120 deg/s at
             3 Hz in quadrature, p 60 deg/s at 4 Hz.
Standard library only; `python3 make_profile.py` rewrites the file
bit for bit (200 Hz, 801 rows).
"""
import math

RATE_HZ = 200
DURATION_S = 4.0


def bump(t, a, b):
    """A Hann bump from a to b (peak 1 at the middle)."""
    if t <= a or t >= b:
        return 0.0
    return 0.5 - 0.5 * math.cos(2 * math.pi * (t - a) / (b - a))


def window(t, a, b, edge=0.1):
    """1 on [a+edge, b-edge], raised-cosine edges, 0 outside [a, b]."""
    if t <= a or t >= b:
        return 0.0
    if t < a + edge:
        return 0.5 - 0.5 * math.cos(math.pi * (t - a) / edge)
    if t > b - edge:
        return 0.5 - 0.5 * math.cos(math.pi * (b - t) / edge)
    return 1.0


def rates(t):
    w = 2 * math.pi
    p = 30 * math.sin(w * 2 * t) * window(t, 0.0, 0.6)
    p += 180 * bump(t, 1.6, 2.4)
    p += 60 * math.sin(w * 4 * (t - 2.4)) * window(t, 2.4, 4.0)
    q = 60 * bump(t, 0.6, 1.6)
    q += 120 * math.sin(w * 3 * (t - 2.4)) * window(t, 2.4, 4.0)
    r = 15 * bump(t, 0.6, 1.6)
    r += 120 * math.cos(w * 3 * (t - 2.4)) * window(t, 2.4, 4.0)
    return p, q, r


with open("boost_turn_terminal.csv", "w") as f:
    f.write("# A missile's body rates (roll p, pitch q, yaw r about its own x, y, z)\n")
    f.write("# for fmscope's gimbal HWIL run; made up by make_profile.py (see README.md)\n")
    f.write("t_s,p_deg_s,q_deg_s,r_deg_s\n")
    for k in range(int(DURATION_S * RATE_HZ) + 1):
        t = k / RATE_HZ
        p, q, r = rates(t)
        f.write(f"{t:.3f},{p:.6f},{q:.6f},{r:.6f}\n")
