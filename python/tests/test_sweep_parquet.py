"""A sweep's results.parquet, read by pyarrow (Apache Arrow's Parquet reader, independent of
the writer in src/sweep/parquet.rs): the table of results.csv, cell for cell, in the column
types the writer chose (INT64 for integers, DOUBLE for numbers, UTF-8 text otherwise) and
with a null where a number is missing (an empty CSV cell).

The binary is `target/release/millsim` (or under $CARGO_TARGET_DIR)."""

from __future__ import annotations

import csv
import math
import os
import subprocess
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

REPO = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
BINARY = TARGET / "release" / "millsim"


def test_results_parquet_is_the_csv_table(tmp_path):
    # Two controllers, two control periods, and points that diverge (K_P = 1e13 on joint 1),
    # so that text, integer and number columns and empty cells (the diverged rows' metrics,
    # the completed rows' message) are all there.
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        f'[sweep]\nscenario = "{REPO / "models/paper_scenario.toml"}"\n'
        'controllers = ["idpd", "idpd-hc"]\n'
        "[set]\ntiming.duration_s = 0.1\ntiming.transient_s = 0.02\n"
        "[grid]\ntiming.control_period_steps = [1, 5]\n"
        "controller.kp_per_s2 = [[22500.0, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0], "
        "[1e13, 22500.0, 22500.0, 22500.0, 16900.0, 16900.0]]\n"
    )
    out = tmp_path / "out"
    done = subprocess.run([str(BINARY), "sweep", str(spec), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    with open(out / "results.csv", newline="") as f:
        header, *rows = list(csv.reader(f))
    table = pq.read_table(out / "results.parquet")
    assert table.column_names == header
    assert table.num_rows == len(rows) == 8
    kinds = set()
    nulls = 0
    for name in header:
        column = table.column(name)
        kind = column.type
        kinds.add(str(kind))
        assert kind in (pa.int64(), pa.float64(), pa.string()), (name, kind)
        for row, value in zip(rows, column.to_pylist()):
            cell = row[header.index(name)]
            if cell == "" and value is None:
                nulls += 1
            elif kind == pa.int64():
                assert value == int(cell), (name, cell, value)
            elif kind == pa.float64():
                expected = float(cell)
                assert value == expected or (math.isnan(value) and math.isnan(expected)), (
                    name, cell, value)
            else:
                # An empty text (a completed row's message) is an empty cell in the CSV too.
                assert value == cell, (name, cell, value)
    assert kinds == {"int64", "double", "string"}, kinds
    assert nulls > 0
