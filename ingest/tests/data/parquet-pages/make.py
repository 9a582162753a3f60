"""Writes the Parquet files of this folder with pyarrow (26.0.1 here), in
page layouts that polars' Rust writer does not make: data pages v2, nulls
as bit-packed definition levels, several pages per chunk, and two layouts
the fast path hands to polars (snappy, dictionary pages). Run from this
folder: python3 make.py"""
import math
import pyarrow as pa
import pyarrow.parquet as pq

n = 3000
t = [i / 4000.0 for i in range(n)]
demand = [math.sin(0.01 * i) for i in range(n)]
pos = [0.5 * d for d in demand]
# dp: missing in runs and at scattered rows (bit-packed and RLE levels).
dp = [None if (i % 7 == 3 or 1000 <= i < 1200) else 100.0 * d + 0.125 for i, d in enumerate(demand)]
vel = [float(i % 13) for i in range(n)]  # few distinct values: dictionary-friendly
table = pa.table(
    {"t": t, "demand_pos": demand, "pos": pos, "dp": dp, "vel": vel},
    schema=pa.schema(
        [
            pa.field("t", pa.float64(), nullable=False),
            pa.field("demand_pos", pa.float64()),
            pa.field("pos", pa.float64()),
            pa.field("dp", pa.float64()),
            pa.field("vel", pa.float64()),
        ],
        metadata={"axis": "inner", "table": "fms-2"},
    ),
)
common = dict(row_group_size=1024, data_page_size=2048, write_statistics=False)
pq.write_table(table, "v2_zstd.parquet", data_page_version="2.0", compression="zstd",
               use_dictionary=False, **common)
pq.write_table(table, "v2_plain.parquet", data_page_version="2.0", compression="none",
               use_dictionary=False, **common)
pq.write_table(table, "v1_zstd.parquet", data_page_version="1.0", compression="zstd",
               use_dictionary=False, **common)
pq.write_table(table, "v1_snappy.parquet", data_page_version="1.0", compression="snappy",
               use_dictionary=False, **common)
pq.write_table(table, "v2_dictionary.parquet", data_page_version="2.0", compression="zstd",
               use_dictionary=True, **common)

# A footer with what the files above leave out, every field polars'
# footer decoder reads by id (ingest's footer walk must accept them all):
# column statistics, a page index, sorting columns, logical types
# (string, timestamp with a zone, decimal, date, time, int8, bool).
from datetime import date, datetime, time, timezone
from decimal import Decimal

rich = table.append_column("label", pa.array([f"s{i % 5}" for i in range(n)]))
rich = rich.append_column("stamp", pa.array(
    [datetime(2026, 1, 1, tzinfo=timezone.utc)] * n, pa.timestamp("us", tz="UTC")))
rich = rich.append_column("gain", pa.array([Decimal("1.25")] * n, pa.decimal128(9, 3)))
rich = rich.append_column("day", pa.array([date(2026, 1, 2)] * n, pa.date32()))
rich = rich.append_column("tod", pa.array([time(12, 0)] * n, pa.time64("us")))
rich = rich.append_column("mode", pa.array([i % 3 for i in range(n)], pa.int8()))
rich = rich.append_column("ok", pa.array([i % 2 == 0 for i in range(n)]))
rich = rich.replace_schema_metadata({"axis": "inner", "table": "fms-2"})
pq.write_table(rich, "footer_rich.parquet", row_group_size=1024, compression="zstd",
               write_statistics=True, write_page_index=True,
               sorting_columns=[pq.SortingColumn(0)])
