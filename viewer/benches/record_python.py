"""The Python peer of benches/record.rs: the same time series written to an
.rrd with the official rerun SDK, in the same slices.

usage: record_python.py COLS_DIR OUT.rrd SLICE_ROWS
COLS_DIR holds t.f64 (times [s]) and manifest.json [{entity, file}] with
one float64 file per entity. Loading the files is not timed; creating the
recording, sending every column and flushing it to disk is. Prints
{"seconds", "bytes"}.
"""

import json
import os
import sys
import time

import numpy as np
import rerun as rr


def main() -> None:
    cols, out, slice_rows = sys.argv[1], sys.argv[2], int(sys.argv[3])
    t = np.fromfile(os.path.join(cols, "t.f64"), dtype="<f8")
    manifest = json.load(open(os.path.join(cols, "manifest.json")))
    series = [(m["entity"], np.fromfile(os.path.join(cols, m["file"]), dtype="<f8")) for m in manifest]
    t0 = time.perf_counter()
    rec = rr.RecordingStream("fmscope-bench-python")
    rec.save(out)
    for entity, v in series:
        for a in range(0, len(t), slice_rows):
            b = min(a + slice_rows, len(t))
            rec.send_columns(
                entity,
                indexes=[rr.TimeColumn("t", duration=t[a:b])],
                columns=rr.Scalars.columns(scalars=v[a:b]),
            )
    rec.flush()
    rec.disconnect()
    seconds = time.perf_counter() - t0
    json.dump({"seconds": seconds, "bytes": os.path.getsize(out)}, sys.stdout)


if __name__ == "__main__":
    main()
