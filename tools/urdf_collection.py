#!/usr/bin/env python3
"""Runs every serial-arm URDF of a robot collection through `tpm run` on a circle scene.

For each URDF: the chain is the root link to the leaf with the most revolute joints on its
path (then the fewest prismatic ones, so a tool point wins over a finger); q0 bends every
joint away from 0 (mid-range plus a quarter of the range, at most 0.5 rad, alternating in
sign); a 5 cm circle, one lap in 8 s; a ball 1 m from the base; every controller key at its
default (end-effector: the tip link; elevation axis: the chain's default; whole-arm control
points). Prints a Markdown table: robot, chain used, outcome (contacts, end-effector error,
the physics arm's largest lag behind the command and the strict MCAP check, with any joint tpm
warned cannot hold the arm against gravity and when the lag passed 1e-2 rad, with the share of
the effort limit holding the arm took there; or the located reason tpm refused it).

    python3 tools/urdf_collection.py --tpm target/release/tpm --out /tmp/collection \
        --package-dir DIR [--package-dir DIR...] LABEL=URDF [LABEL=URDF...]
"""
import argparse
import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET


def chain_of(urdf):
    root = ET.parse(urdf).getroot()
    joints = {}
    for j in root.findall("joint"):
        joints[j.find("child").get("link")] = j
    links = [l.get("name") for l in root.findall("link")]
    parents = {j.find("parent").get("link") for j in joints.values()}
    roots = [l for l in links if l not in joints]
    leaves = [l for l in links if l not in parents]
    if len(roots) != 1:
        return None, "roots: " + ", ".join(roots)
    best = None
    for leaf in leaves:
        path, link = [], leaf
        while link in joints:
            path.append(joints[link])
            link = joints[link].find("parent").get("link")
        path.reverse()
        rev = sum(j.get("type") in ("revolute", "continuous") for j in path)
        pri = sum(j.get("type") == "prismatic" for j in path)
        key = (rev, -pri, len(path))
        if best is None or key > best[0]:
            best = (key, leaf, [j for j in path if j.get("type") != "fixed"])
    _, tip, moving = best
    return (roots[0], tip, moving), None


def q0_of(moving):
    q = []
    for i, j in enumerate(moving):
        lim = j.find("limit")
        sign = 1.0 if i % 2 == 0 else -1.0
        if j.get("type") == "continuous" or lim is None or lim.get("lower") is None:
            q.append(0.5 * sign)
            continue
        lo, hi = float(lim.get("lower", 0)), float(lim.get("upper", 0))
        mid, rng = 0.5 * (lo + hi), hi - lo
        q.append(min(max(mid + sign * min(0.5, 0.25 * rng), lo), hi))
    return q


SCENE = """name = "{name}"
robot = "{robot}"
package_dirs = [{dirs}]
base_link = "{base}"
tip_link = "{tip}"
q0 = [{q0}]
duration = 9.0
dt = 0.001
physics = "rapier"
output = "{out}"

[trajectory]
type = "circle"
radius = 0.05
normal = [1.0, 0.0, 0.0]
start_direction = [0.0, -0.7071, 0.7071]
time_law = "quintic"
period = 8.0

[controller]
policy = "on-danger"
solver = "tpm"
kp_ee = 4.0
kp_elevation = 2.0
critical = 0.1
dangerous = 0.2
repulsion_ee = {{ v_max = 0.5, rho = 0.25, alpha = 6.0 }}
repulsion_cp = {{ v_max = 0.5, rho = 0.25, alpha = 6.0 }}

[[obstacles]]
name = "ball"
shape = {{ type = "ball", radius = 0.05 }}
position = [0.7, -0.7, 0.1]
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tpm", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--validator", default=os.path.join(os.path.dirname(__file__),
                                                        "../../shared/tools/mcap-check/validate_mcap.py"))
    ap.add_argument("--package-dir", action="append", default=[])
    ap.add_argument("robots", nargs="+")
    a = ap.parse_args()
    if not os.path.isfile(a.validator):
        sys.exit(f"error: no MCAP validator at {a.validator}: give --validator")
    os.makedirs(a.out, exist_ok=True)
    print("| robot | chain used | outcome |")
    print("| --- | --- | --- |")
    for item in a.robots:
        label, urdf = item.split("=", 1)
        urdf = os.path.abspath(urdf)
        chain, why = chain_of(urdf)
        if chain is None:
            print(f"| {label} | - | not a single tree ({why}) |")
            continue
        base, tip, moving = chain
        q0 = q0_of(moving)
        log = os.path.join(a.out, label + ".mcap")
        scene = os.path.join(a.out, label + ".toml")
        dirs = ", ".join(f'"{os.path.abspath(d)}"' for d in a.package_dir)
        with open(scene, "w") as f:
            f.write(SCENE.format(name=label, robot=urdf, dirs=dirs, base=base, tip=tip,
                                 q0=", ".join(f"{v:.4f}" for v in q0), out=log))
        used = f"`{base}` -> `{tip}` ({len(moving)} joints)"
        r = subprocess.run([a.tpm, "run", scene], capture_output=True, text=True)
        if r.returncode != 0:
            reason = (r.stderr.strip().splitlines() or ["?"])[-1]
            reason = reason.replace(os.path.dirname(urdf), "…").replace(a.out, "…")
            print(f"| {label} | {used} | refused (exit {r.returncode}): {reason} |")
            continue
        contacts = ee = lag = onset = None
        for line in r.stdout.splitlines():
            if line.startswith("contacts"):
                contacts = int(line.split()[-1])
            if line.startswith("end_effector ") and "position" in line:
                ee = float(line.split()[2])
            if line.startswith("physics lag max"):
                lag = float(line.split()[3])
            m = re.match(r"physics lag passed (\S+) at (\S+) s \((\S+)\): holding the arm there "
                         r"takes \S+ \S+( m)?, (\S+)% of its effort limit", line)
            if m:
                onset = f"lag passed {m[1]} at {m[2]} s on `{m[3]}`, holding it {m[5]}% of its effort"
        warned = []
        for line in r.stderr.splitlines():
            m = re.search(r"joint `([^`]+)` needs ([0-9.]+) (N m|N) .* effort limit of ([0-9.e+-]+)", line)
            if line.startswith("warning: ") and m:
                warned.append(f"`{m[1]}` needs {float(m[2]):.1f} {m[3]} to hold q0, limit {m[4]}")
        v = subprocess.run([sys.executable, a.validator, log, "--strict", "--quiet"],
                           capture_output=True, text=True)
        check = (v.stdout.strip().splitlines() or ["?"])[-1].split(":")[0]
        note = f"; warned: {', '.join(warned)}" if warned else ""
        note += f"; {onset}" if onset else ""
        print(f"| {label} | {used} | {contacts} contacts, end-effector error max {ee * 1000:.2f} mm, "
              f"lag max {lag:.1e} rad, MCAP {check}{note} |")
        os.remove(log)


if __name__ == "__main__":
    main()
