"""Helpers of benches/peers/run.sh (standard library only).

    report.py check PINOCCHIO.json TPM.json     the peer computed what tpm computes (1e-9)
    report.py criterion HOME ID ROUND           a criterion median as one JSON line
    report.py peer ROUND < LINE                 a peer bench's JSON line, tagged with the round
    report.py wall ROUND ID CMD...              the median wall time of 3 runs of CMD
    report.py table ROUNDS.jsonl ROUNDS         the ranges over the rounds and the ratios
"""

import json
import math
import os
import platform
import subprocess
import sys
import time


def check(pinocchio_path, tpm_path):
    pin = json.load(open(pinocchio_path))
    tpm = json.load(open(tpm_path))
    points = {p["link"]: p for p in tpm["points"]}
    worst = 0.0

    def compare(name, a, b):
        nonlocal worst
        d = max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb))
        worst = max(worst, d)
        if d > 1e-9:
            sys.exit(f"error: {name}: Pinocchio and tpm differ by {d:.3e}")

    compare("flange Jacobian", pin["flange"], points["flange"]["jacobian"])
    compare("elbow Jacobian", pin["elbow"], points["link_4"]["jacobian"])
    compare("upper-arm point Jacobian", pin["upper_arm"], points["link_3"]["jacobian"])
    # eq. (8): d cos(phi) / dq = grad^T (J_to - J_from), p = p_link6 - p_link5, from tpm's
    # point Jacobians of the two frame origins.
    a, b = points["link_5"], points["link_6"]
    p = [y - x for x, y in zip(a["position"], b["position"])]
    n2 = sum(x * x for x in p)
    n = math.sqrt(n2)
    grad = [-p[0] * p[2] / (n2 * n), -p[1] * p[2] / (n2 * n), (n2 - p[2] * p[2]) / (n2 * n)]
    jac_cos = [
        sum(g * (jb[c] - ja[c]) for g, ja, jb in zip(grad, a["jacobian"], b["jacobian"]))
        for c in range(len(a["jacobian"][0]))
    ]
    compare("elevation Jacobian", pin["elevation_cos"], [jac_cos])
    if abs(pin["cos_phi"] - p[2] / n) > 1e-12:
        sys.exit(f"error: cos(phi): Pinocchio {pin['cos_phi']} against tpm {p[2] / n}")
    print(
        f"OK: Pinocchio's Jacobians equal tpm kinematics' within {worst:.1e}; "
        f"cos(phi) = {pin['cos_phi']:.12f} in both"
    )


def criterion(home, wanted, round_):
    for dirpath, _, files in os.walk(home):
        if os.path.basename(dirpath) == "new" and "benchmark.json" in files:
            meta = json.load(open(os.path.join(dirpath, "benchmark.json")))
            if meta.get("full_id") == wanted:
                est = json.load(open(os.path.join(dirpath, "estimates.json")))
                print(json.dumps({
                    "round": int(round_), "id": wanted, "side": "tpm",
                    "median_ns": est["median"]["point_estimate"],
                }))
                return
    sys.exit(f"error: no criterion result for `{wanted}` under {home}")


def peer(round_):
    r = json.loads(sys.stdin.readline())
    r.update(round=int(round_), side="peer")
    print(json.dumps(r))


def unit(ns):
    for scale, name in ((1e9, "s"), (1e6, "ms"), (1e3, "µs"), (1.0, "ns")):
        if ns >= 0.9995 * scale:
            return scale, name
    return 1.0, "ns"


def span(values):
    lo, hi = min(values), max(values)
    scale, name = unit(hi)
    digits = 0 if scale == 1.0 else (3 if name == "s" else 2)
    return f"{lo / scale:.{digits}f}–{hi / scale:.{digits}f} {name}"


def ratios(values):
    return f"{min(values):.2f}–{max(values):.2f}"


def wall(round_, id_, *cmd):
    """The median wall time of three runs of `cmd` (its output discarded)."""
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    times.sort()
    print(json.dumps({"round": int(round_), "id": id_, "side": "tpm",
                      "median_ns": times[1] * 1e9}))


def machine():
    cpu = "?"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip() or "?"
    except OSError:
        commit = "?"
    return (f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {commit}, {cpu}, "
            f"{os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"load average {load:.1f} at the end")


def table(path, rounds):
    rows = [json.loads(line) for line in open(path)]
    by = {}
    peers = {}
    for r in rows:
        by.setdefault((r["id"], r["side"]), {})[r["round"]] = r["median_ns"]
        if r["side"] == "peer":
            peers[r["id"]] = r["peer"]

    def per_round(a, b):
        ra, rb = by[a], by[b]
        return [ra[k] / rb[k] for k in sorted(ra) if k in rb]

    print(f"Measured {machine()}; {rounds} interleaved rounds, median of each benchmark per "
          "round, ranges are min–max over the rounds.\n")
    print("| what | tpm | peer | tpm / peer |")
    print("| --- | --- | --- | --- |")
    labels = {
        "lwr4 tick: fk + 3 point jacobians + elevation jacobian":
            "kinematics tick: FK, 3 point Jacobians, elevation Jacobian",
        "physics_step_lwr4_one_ball": "one physics step, LWR4, one ball, 1 ms",
    }
    for id_, label in labels.items():
        t, p = by.get((id_, "tpm")), by.get((id_, "peer"))
        if not t or not p:
            continue
        print(f"| {label} (`{id_}`) | {span(t.values())} | {peers[id_]} "
              f"{span(p.values())} | {ratios(per_round((id_, 'tpm'), (id_, 'peer')))} |")
    print("\n| tpm alone | median range | TPM / Siciliano–Slotine |")
    print("| --- | --- | --- |")
    for (id_, side), v in by.items():
        if side != "tpm" or id_ in labels or id_.endswith("/ss"):
            continue
        ss = id_[: -len("/tpm")] + "/ss" if id_.endswith("/tpm") else None
        r = ratios(per_round((id_, "tpm"), (ss, "tpm"))) if ss and (ss, "tpm") in by else ""
        print(f"| `{id_}` | {span(v.values())} | {r} |")


def main():
    cmd, args = sys.argv[1], sys.argv[2:]
    {"check": check, "criterion": criterion, "peer": peer, "wall": wall, "table": table}[cmd](*args)


if __name__ == "__main__":
    main()
