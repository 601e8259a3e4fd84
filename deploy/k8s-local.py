#!/usr/bin/env python3
"""Check a Kubernetes Indexed Job file against what `tpm sweep --shard auto` reads, and run its
pods here, one after the other, as the Job controller would start them.

    python3 deploy/k8s-local.py deploy/k8s-sweep-job.yaml
    python3 deploy/k8s-local.py deploy/k8s-sweep-job.yaml --results DIR [--shards K] \
        [--podman IMAGE] [-- EXTRA TPM ARGS...]

Without --results it only checks the contract (exit 1 and one line per fault):
- the file holds one batch/v1 Job with completionMode Indexed, a restartPolicy a Job allows,
  parallelism at most completions;
- its container sets TPM_SHARD_COUNT to completions (tpm reads the shard count from it and the
  index from JOB_COMPLETION_INDEX, which Kubernetes sets);
- the container runs `tpm sweep ... --shard auto` into a folder named by $JOB_COMPLETION_INDEX,
  on a mounted volume, and the sweep file it names is in the repository;
- each volume claim it mounts is defined in the file.

With --results DIR it then runs pod i = 0 .. K-1 (K = completions, or --shards K, which
replaces both completions and TPM_SHARD_COUNT as the file says to change them together) with the
container's env, JOB_COMPLETION_INDEX = i, the container's command and args (EXTRA appended),
and the volume's mountPath standing for DIR:
- on this host (default), from the repository root, which holds what the image's WORKDIR
  /tpm holds (robots/, scenes/), with `tpm` from PATH;
- or with --podman IMAGE, in the container: `podman run --entrypoint COMMAND -v DIR:MOUNT`,
  as the kubelet overrides the image's ENTRYPOINT with `command` and its CMD with `args`.
Then `tpm sweep merge DIR/shard-* --out ...` joins them.
"""

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def load(path):
    with open(path, encoding="utf-8") as f:
        docs = [d for d in yaml.safe_load_all(f) if d is not None]
    jobs = [d for d in docs if d.get("kind") == "Job"]
    claims = {
        d["metadata"]["name"] for d in docs if d.get("kind") == "PersistentVolumeClaim"
    }
    if len(jobs) != 1:
        sys.exit(f"{path}: expected one Job, found {len(jobs)}")
    return jobs[0], claims


def contract(path, job, claims):
    """The faults of the job file, as messages."""
    faults = []
    spec = job.get("spec", {})
    if job.get("apiVersion") != "batch/v1":
        faults.append(f"apiVersion is {job.get('apiVersion')!r}, expected 'batch/v1'")
    if spec.get("completionMode") != "Indexed":
        faults.append(
            f"completionMode is {spec.get('completionMode')!r}: without 'Indexed' Kubernetes "
            "sets no JOB_COMPLETION_INDEX"
        )
    completions = spec.get("completions")
    if not isinstance(completions, int) or completions < 1:
        faults.append(f"completions is {completions!r}, expected a whole number >= 1")
    parallelism = spec.get("parallelism", 1)
    if isinstance(completions, int) and parallelism > completions:
        faults.append(f"parallelism {parallelism} > completions {completions}")
    pod = spec.get("template", {}).get("spec", {})
    if pod.get("restartPolicy") not in ("Never", "OnFailure"):
        faults.append(
            f"restartPolicy is {pod.get('restartPolicy')!r}: a Job needs Never or OnFailure"
        )
    containers = pod.get("containers", [])
    if len(containers) != 1:
        faults.append(f"expected one container, found {len(containers)}")
        return faults
    c = containers[0]
    env = {e["name"]: e.get("value") for e in c.get("env", [])}
    if env.get("TPM_SHARD_COUNT") != str(completions):
        faults.append(
            f"TPM_SHARD_COUNT is {env.get('TPM_SHARD_COUNT')!r} but completions is "
            f"{completions}: tpm would split the scenes into the wrong number of shards"
        )
    line = " ".join(c.get("command", []) + c.get("args", []))
    if not re.search(r"\btpm sweep\b", line) or "--shard auto" not in line:
        faults.append(f"the container does not run `tpm sweep ... --shard auto`: {line!r}")
    out = re.search(r"--out\s+(\S+)", line)
    if not out or "JOB_COMPLETION_INDEX" not in out.group(1):
        faults.append("`--out` is not a folder named by $JOB_COMPLETION_INDEX: shards would clash")
    mounts = c.get("volumeMounts", [])
    if out and not any(out.group(1).strip("\"'").startswith(m["mountPath"]) for m in mounts):
        faults.append(f"`--out {out.group(1)}` is not on a mounted volume: the results die with the pod")
    sweep = re.search(r"tpm sweep\s+(\S+)", line)
    if sweep and not (ROOT / sweep.group(1)).is_file():
        faults.append(f"the sweep file {sweep.group(1)} is not in the repository (the image's /tpm)")
    volumes = {v["name"]: v for v in pod.get("volumes", [])}
    for m in mounts:
        v = volumes.get(m["name"])
        if v is None:
            faults.append(f"volumeMount {m['name']!r} has no volume")
        elif "persistentVolumeClaim" in v:
            claim = v["persistentVolumeClaim"]["claimName"]
            if claim not in claims:
                faults.append(f"the volume claim {claim!r} is not defined in {path}")
    return faults


def run_pods(job, results, shards, podman, extra):
    spec = job["spec"]
    c = spec["template"]["spec"]["containers"][0]
    count = shards or spec["completions"]
    env = {e["name"]: e["value"] for e in c.get("env", [])}
    env["TPM_SHARD_COUNT"] = str(count)
    mount = c["volumeMounts"][0]["mountPath"]
    command, args = c.get("command", []), c.get("args", [])
    args = args[:-1] + [args[-1] + "".join(f" {a}" for a in extra)] if args else extra
    results = Path(results).resolve()
    results.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        pod_env = dict(env, JOB_COMPLETION_INDEX=str(i))
        if podman:
            argv = ["podman", "run", "--rm", "--entrypoint", command[0], "-v", f"{results}:{mount}"]
            for k, v in pod_env.items():
                argv += ["-e", f"{k}={v}"]
            argv += [podman] + command[1:] + args
            run_env = None
        else:
            argv = command + [a.replace(mount, str(results)) for a in args]
            run_env = dict(os.environ, **pod_env)
        print(f"pod {i}/{count}: {' '.join(argv)}", flush=True)
        code = subprocess.run(argv, env=run_env, cwd=ROOT).returncode
        if code != 0:
            sys.exit(f"pod {i} exited {code}")


def main():
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], epilog="-- EXTRA...: appended to tpm's args"
    )
    p.add_argument("job")
    p.add_argument("--results", help="run the pods with the volume's mountPath as this folder")
    p.add_argument("--shards", type=int, help="completions and TPM_SHARD_COUNT for the run")
    p.add_argument("--podman", metavar="IMAGE", help="run each pod in this image with podman")
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    a = p.parse_args(argv[: len(argv) - len(extra) - (1 if extra else 0)])
    job, claims = load(a.job)
    faults = contract(a.job, job, claims)
    for f in faults:
        print(f"{a.job}: {f}", file=sys.stderr)
    if faults:
        sys.exit(1)
    s = job["spec"]
    print(
        f"{a.job}: OK (Indexed, completions {s['completions']} = TPM_SHARD_COUNT, "
        f"parallelism {s.get('parallelism', 1)}, --shard auto)"
    )
    if a.results:
        run_pods(job, a.results, a.shards, a.podman, extra)


if __name__ == "__main__":
    main()
