"""Read an .rrd with the official rerun SDK and summarise it as JSON.

usage: read_rrd.py FILE.rrd [DUMP_DIR ENTITY...]

Prints {"recordings", "blueprints", "stores", "entities": {path: {...}}}
("stores": each recording's application and recording id) where each
entity has: static (every chunk static), rows, timelines, components, and
for a series' style its names, for Scalars the number of values and of rows, the values per row (width),
their sum, the first and last row's values and times [ns]; for text the
texts. With DUMP_DIR, each named entity's times [ns, int64 LE] and values
[float64 LE, row-major: width per row] are written to DUMP_DIR/<k>.t and
DUMP_DIR/<k>.v, k its index in the list, sorted by time.
"""

import json
import sys

import numpy as np
import pyarrow as pa
import rerun.experimental as rrx


def main() -> None:
    path = sys.argv[1]
    dump_dir = sys.argv[2] if len(sys.argv) > 2 else None
    dump = sys.argv[3:]
    reader = rrx.RrdReader(path)
    out = {
        "recordings": len(reader.recordings()),
        "blueprints": len(reader.blueprints()),
        "stores": [
            {"application_id": r.application_id, "recording_id": r.recording_id}
            for r in reader.recordings()
        ],
        "entities": {},
    }
    series = {}
    for ch in reader.stream():
        rb = ch.to_record_batch()
        e = out["entities"].setdefault(
            ch.entity_path,
            {"static": bool(ch.is_static), "rows": 0, "timelines": [], "components": [], "texts": []},
        )
        # Static only if every chunk of the entity is (a series' style is
        # static, its samples are not).
        e["static"] = e["static"] and bool(ch.is_static)
        e["rows"] += rb.num_rows
        for tl in ch.timeline_names:
            if tl not in e["timelines"]:
                e["timelines"].append(tl)
        for name in rb.schema.names:
            if name != "rerun.controls.RowId" and name not in ch.timeline_names and name not in e["components"]:
                e["components"].append(name)
        if "Scalars:scalars" in rb.schema.names and "t" in rb.schema.names:
            col = rb.column("Scalars:scalars")
            lengths = col.value_lengths().to_numpy(zero_copy_only=False)
            values = col.flatten().to_numpy(zero_copy_only=False)
            t = rb.column("t").cast(pa.int64()).to_numpy(zero_copy_only=False)
            s = series.setdefault(ch.entity_path, {"t": [], "v": [], "len": []})
            s["t"].append(t)
            s["v"].append(values)
            s["len"].append(lengths)
        if "SeriesLines:names" in rb.schema.names:
            e["names"] = [str(x) for x in rb.column("SeriesLines:names").flatten().to_pylist()]
        for text_col in ("TextDocument:text", "TextLog:text"):
            if text_col in rb.schema.names:
                e["texts"].extend(str(x) for x in rb.column(text_col).to_pylist())
    for p, s in series.items():
        t = np.concatenate(s["t"])
        v = np.concatenate(s["v"])
        lengths = np.concatenate(s["len"])
        width = int(lengths[0]) if len(lengths) else 0
        e = out["entities"][p]
        e["scalars"] = {
            "n": int(len(v)),
            "rows": int(len(lengths)),
            "width": width,
            "uniform_width": bool(np.all(lengths == width)),
            "sum": float(np.sum(v)),
        }
        if width and np.all(lengths == width):
            order = np.argsort(t, kind="stable")
            rows = v.reshape(-1, width)[order]
            ts = t[order]
            e["scalars"].update(
                first=rows[0].tolist(),
                last=rows[-1].tolist(),
                t_first_ns=int(ts[0]),
                t_last_ns=int(ts[-1]),
            )
            if dump_dir and p in dump:
                k = dump.index(p)
                ts.astype("<i8").tofile(f"{dump_dir}/{k}.t")
                rows.astype("<f8").tofile(f"{dump_dir}/{k}.v")
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
