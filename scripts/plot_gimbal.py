#!/usr/bin/env python3
"""The gimbal picture of the README from a three-axis log of
`fmscope simulate --gimbal` (MCAP, read with the `mcap` package):
per axis, the tracking error with the coupling (MuJoCo frames) and
without it (the one-axis plant), their difference (the error the
coupling adds), and the coupling torque beside the actuator's torque.

    python3 scripts/plot_gimbal.py hwil.mcap docs/img/gimbal-hwil.png "title"
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

AXES = ["outer", "middle", "inner"]


def read(path):
    """{axis: {signal: [values]}} with `t` from the messages' log times."""
    out = {a: {"t": []} for a in AXES}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            parts = channel.topic.split("/")
            if len(parts) < 3 or parts[2] not in out:
                continue
            cols = out[parts[2]]
            row = json.loads(message.data)
            if "pos" in row or "true_pos" in row:
                cols["t"].append(message.log_time * 1e-9)
            for k, v in row.items():
                cols.setdefault(k, []).append(v)
    return out


def main():
    path, png = sys.argv[1], sys.argv[2]
    title = sys.argv[3] if len(sys.argv) > 3 else path
    log = read(path)
    fig, ax = plt.subplots(3, 3, figsize=(15, 8), sharex=True)
    for i, a in enumerate(AXES):
        c = log[a]
        t = c["t"]
        n = min(len(t), len(c["true_pos"]), len(c["demand_pos"]))
        err = [c["true_pos"][k] - c["demand_pos"][k] for k in range(n)]
        one = [c["true_pos_one_axis"][k] - c["demand_pos"][k] for k in range(n)]
        ax[i, 0].plot(t[:n], one, lw=0.8, label="one-axis plant (no coupling)")
        ax[i, 0].plot(t[:n], err, lw=0.8, label="MuJoCo gimbal (coupled)")
        ax[i, 0].set_ylabel(f"{a}: pos − demand [deg]")
        added = [1e3 * (x - y) for x, y in zip(err, one)]
        ax[i, 1].plot(t[:n], added, lw=0.8, color="C3")
        ax[i, 1].set_ylabel(f"{a}: coupled − one-axis [mdeg]")
        ax[i, 2].plot(t[:n], c["actuator_torque_n_m"][:n], lw=0.8, label="actuator Dm·Δp")
        ax[i, 2].plot(t[:n], c["coupling_torque_n_m"][:n], lw=0.8, label="coupling")
        ax[i, 2].set_ylabel(f"{a}: torque [N·m]")
    ax[0, 0].legend(loc="upper left", fontsize=8)
    ax[0, 2].legend(loc="upper left", fontsize=8)
    for j in range(3):
        ax[2, j].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png, dpi=90)


if __name__ == "__main__":
    main()
