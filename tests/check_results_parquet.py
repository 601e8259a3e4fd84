"""Reads a tpm sweep's results.parquet with pyarrow, an independent Parquet reader, and checks
it against the sweep's other outputs: the documented columns and types, one row per run of
timing.csv in the same order, every scene file present, and the summary's run count.

    python3 tests/check_results_parquet.py DIR        # prints OK or FAIL: reason; exit 0 or 1
"""

import csv
import math
import pathlib
import sys

import pyarrow.parquet as pq

INT, FLOAT, BOOL, TEXT = "int64", "double", "bool", "string"
COLUMNS = [
    ("index", INT), ("setting_index", INT), ("setting", TEXT), ("policy", TEXT),
    ("solver", TEXT), ("path", TEXT), ("obstacles", INT), ("moving_obstacles", INT),
    ("redraws_intersecting", INT), ("redraws_unreachable", INT), ("status", TEXT),
    ("collision_free", BOOL), ("contacts", INT), ("min_distance", FLOAT),
    ("min_distance_ee", FLOAT), ("time_below_critical", FLOAT),
    ("time_below_dangerous", FLOAT), ("ee_error_max", FLOAT), ("ee_error_rms", FLOAT),
    ("ee_error_final", FLOAT), ("elevation_error_max", FLOAT), ("elevation_error_rms", FLOAT),
    ("elevation_error_final", FLOAT), ("reorderings", INT), ("peak_joint_rate", FLOAT),
    ("peak_joint_rate_ratio", FLOAT), ("peak_joint_acceleration", FLOAT),
    ("min_velocity_scale", FLOAT), ("velocity_limited_ticks", INT),
    ("position_limited_ticks", INT), ("physics_lag_max", FLOAT), ("ticks", INT),
    ("simulated_time", FLOAT),
]


def check(out: pathlib.Path) -> str | None:
    table = pq.read_table(out / "results.parquet")
    got = [(f.name, str(f.type)) for f in table.schema]
    if got != COLUMNS:
        return f"columns {got}"
    rows = table.to_pylist()
    with open(out / "timing.csv", newline="") as f:
        timing = list(csv.DictReader(f))
    if [(int(t["index"]), t["setting"]) for t in timing] != [(r["index"], r["setting"]) for r in rows]:
        return "timing.csv does not list the runs of results.parquet in order"
    if rows != sorted(rows, key=lambda r: (r["index"], r["setting_index"])):
        return "rows are not sorted by index, then setting"
    for r in rows:
        if not (out / "scenes" / f"{r['index']}.toml").exists():
            return f"scene {r['index']} has no scene file"
        if r["collision_free"] != (r["status"] == "ok" and r["contacts"] == 0):
            return f"row {r['index']} {r['setting']}: collision_free disagrees with contacts"
        if r["status"] == "ok" and not (0 <= r["ee_error_rms"] <= r["ee_error_max"] + 1e-12):
            return f"row {r['index']} {r['setting']}: RMS error above the maximum"
        lag = r["physics_lag_max"]
        if r["status"] == "ok" and not (lag is None or math.isnan(lag) or lag >= 0):
            return f"row {r['index']} {r['setting']}: physics lag {lag}"
    summary = (out / "summary.md").read_text()
    if f"{len(rows)} of {len(rows)} runs finished" not in summary:
        return "summary.md does not count the rows"
    return None


if __name__ == "__main__":
    failure = check(pathlib.Path(sys.argv[1]))
    print("OK" if failure is None else f"FAIL: {failure}")
    sys.exit(0 if failure is None else 1)
