"""read_log of a 10-minute 4 kHz MCAP into polars, against the Python
`mcap` package (JSON messages decoded into columns, then a polars frame)
and against polars.read_parquet of the same data, in the same run.

    python3 python/bench/read_log.py            # FMSCOPE_BENCH_MINUTES=1 for a short run

Each reader reads the file once to warm the page cache, then REPEAT times;
the table gives the median. All three end with the same polars DataFrame
(checked: equal columns, or for the mcap package equal values).
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import polars as pl
from mcap.reader import make_reader

import fmscope

MINUTES = float(os.environ.get("FMSCOPE_BENCH_MINUTES", "10"))
REPEAT = int(os.environ.get("FMSCOPE_BENCH_REPEAT", "3"))


def mcap_package(path: Path) -> pl.DataFrame:
    """The Python `mcap` package: every message's JSON into columns, one
    frame per channel, joined on time (all channels here share the times)."""
    chans: dict[str, tuple[list[int], dict[str, list[float]]]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            times, cols = chans.setdefault(channel.topic, ([], {}))
            times.append(message.log_time)
            for k, v in json.loads(message.data).items():
                cols.setdefault(k, []).append(v)
    frames = []
    for times, cols in chans.values():
        frames.append(pl.DataFrame({"t": [x / 1e9 for x in times], **cols}))
    out = frames[0]
    for fr in frames[1:]:
        out = out.join(fr, on="t", how="full", coalesce=True)
    return out.sort("t")


def timed(fn, path: Path) -> tuple[float, pl.DataFrame]:
    fn(path)  # warm the page cache
    secs, last = [], None
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        last = fn(path)
        secs.append(time.perf_counter() - t0)
    return statistics.median(secs), last


def main() -> None:
    d = Path(tempfile.mkdtemp(prefix="fmscope-bench-"))
    duration = 60 * MINUTES
    t0 = time.perf_counter()
    run = fmscope.simulate(
        fmscope.Model.default(), f"multisine 1 60 1.5 {duration}", seed=1, duration=duration
    )
    sim_s = time.perf_counter() - t0
    mcap, parquet = d / "run.mcap", d / "run.parquet"
    fmscope.write_log(run, mcap)
    fmscope.write_log(run, parquet)
    rows, cols = run.frame.height, run.frame.width
    print(f"{MINUTES:g} min at 4 kHz: {rows} rows x {cols} columns (simulated in {sim_s:.1f} s); "
          f"MCAP {mcap.stat().st_size / 1e6:.0f} MB, Parquet {parquet.stat().st_size / 1e6:.0f} MB; "
          f"median of {REPEAT}")

    ours_s, ours = timed(lambda p: fmscope.read_log(p).frame, mcap)
    pkg_s, pkg = timed(mcap_package, mcap)
    pq_s, pq = timed(pl.read_parquet, parquet)
    assert ours.equals(run.frame)
    assert pq.select(ours.columns).equals(ours)
    same = pkg.select(ours.columns)
    assert all((same[c] - ours[c]).abs().max() == 0 for c in ours.columns if c != "t")
    assert (same["t"] - ours["t"]).abs().max() < 1e-9  # ns log times

    mb = mcap.stat().st_size / 1e6
    print(f"| reader | file | seconds | MB/s | × fmscope.read_log |")
    print(f"|---|---|---|---|---|")
    for name, f, s in [
        ("fmscope.read_log (MCAP → polars)", "MCAP", ours_s),
        ("mcap package → polars", "MCAP", pkg_s),
        ("polars.read_parquet", "Parquet", pq_s),
    ]:
        size = mb if f == "MCAP" else parquet.stat().st_size / 1e6
        print(f"| {name} | {f} | {s:.3f} | {size / s:.0f} | {s / ours_s:.2f} |")


if __name__ == "__main__":
    main()
