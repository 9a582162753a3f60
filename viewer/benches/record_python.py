"""The Python peer of benches/record.rs: the same time series written to an
.rrd with the official rerun SDK, in the same slices.

usage: record_python.py COLS_DIR OUT.rrd SLICE_ROWS REPS
COLS_DIR holds t.f64 (times [s]) and manifest.json [{entity, file, width}]
with one float64 file per entity, row-major (width instances per row). Loading the files is not timed; creating the
recording, sending every column and flushing it to disk is, REPS times.
Prints {"seconds": the median, "bytes"}.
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
    series = [
        (m["entity"], np.fromfile(os.path.join(cols, m["file"]), dtype="<f8").reshape(len(t), m["width"]))
        for m in manifest
    ]
    times = []
    for _ in range(int(sys.argv[4])):
        t0 = time.perf_counter()
        rec = rr.RecordingStream("fmscope-bench-python")
        rec.save(out)
        for entity, v in series:
            for a in range(0, len(t), slice_rows):
                b = min(a + slice_rows, len(t))
                rec.send_columns(
                    entity,
                    indexes=[rr.TimeColumn("t", duration=t[a:b])],
                    columns=rr.Scalars.columns(scalars=v[a:b] if v.shape[1] > 1 else v[a:b, 0]),
                )
        rec.flush()
        rec.disconnect()
        times.append(time.perf_counter() - t0)
    times.sort()
    json.dump({"seconds": times[len(times) // 2], "bytes": os.path.getsize(out)}, sys.stdout)


if __name__ == "__main__":
    main()
