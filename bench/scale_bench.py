#!/usr/bin/env python3
"""Strong scaling of `relcam cluster` on a one-node Slurm cluster (bench/SCALE.md).

Starts a one-node Slurm cluster on this machine (scripts/slurm-local.sh; needs root and
Debian's slurm-wlm and munge), renders the same 120-frame job locally (`relcam run`, no
Slurm) and as 1, 2 and 6 array tasks, and reads each task's own figures (frames rendered,
milliseconds per frame, start and end) from OUT/.cluster/tasks/*.json. From the per-frame
cost of a 4K frame it projects a 10,000-frame 4K movie on N nodes like this one.

  bench/scale_bench.py BUILD_DIR [--fast] [--out DIR]

--fast: 24 frames, 1 and 2 tasks, a 1280x720 frame for the projection (a smoke run for CI).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

JOB = """version: 1
name: {name}
panorama: panoramas/city.exr
render:
  metric: {{kind: schwarzschild, r_obs: 20}}
  axis: {{yaw: 180, pitch: 0}}
  camera: {{width: {w}, height: {h}, fov_deg: 90}}
  filter: {filter}
sequence:
  frames: {frames}
  keyframes:
    r_obs: [[0, 20], [1, 4]]
    yaw: [[0, 0], [1, 30]]
outputs: {{png: true, exr: true, movie: {movie}}}
"""


def write_job(d: Path, name, w, h, frames, filt, movie=True) -> Path:
    p = d / f"{name}.yaml"
    p.write_text(JOB.format(name=name, w=w, h=h, frames=frames, filter=filt,
                            movie="true" if movie else "false"))
    return p


def run(cmd, **kw):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        sys.exit(f"scale_bench: {' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stderr}")
    return r


def cluster_run(relcam: Path, job: Path, out: Path, tasks: int, frames: int):
    per_task = -(-frames // tasks)
    t0 = time.monotonic()
    run([relcam, "cluster", "submit", job, "--out", out, "--frames-per-task", per_task,
         "--root", ROOT / "data", "--wait", "--interval", "0.2", "--timeout", "3000"])
    wall = time.monotonic() - t0
    task_json = [json.loads(p.read_text()) for p in sorted((out / ".cluster/tasks").glob("*.json"))]
    result = json.loads((out / "result.json").read_text())
    ms = [t["ms_per_frame"] for t in task_json if t["rendered"] > 0]
    # A task's overhead: its wall time less the time its frames took (start-up, panorama,
    # context, table loads, progress files).
    overhead = [(t["updated_unix"] - t["started_unix"]) * 1e3 - t["ms_per_frame"] * t["rendered"]
                for t in task_json]
    starts = [t["started_unix"] for t in task_json]
    ends = [t["updated_unix"] for t in task_json]
    return {
        "tasks": tasks, "wall_s": wall, "frames": frames,
        "ms_per_frame_median": statistics.median(ms),
        "task_overhead_ms_median": statistics.median(overhead),
        "render_span_s": max(ends) - min(starts),
        "finish_ms": result["figures"]["finish_ms"],
        "movie_ms": result["figures"]["movie_ms"],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("build")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    build = Path(a.build).resolve()
    relcam = build / "relcam"
    out_dir = Path(a.out) if a.out else ROOT / "bench"
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = 24 if a.fast else 120
    task_counts = [1, 2] if a.fast else [1, 2, 6]
    big = (1280, 720) if a.fast else (3840, 2160)
    small = (320, 180) if a.fast else (960, 540)
    filt = "ss2"

    with tempfile.TemporaryDirectory(prefix="relcam-scale-") as tmp:
        tmp = Path(tmp)
        start = subprocess.run([ROOT / "scripts/slurm-local.sh", "start", tmp / "slurm"],
                               capture_output=True, text=True)
        if start.returncode == 77:
            print(f"scale_bench: skipped: {start.stderr.strip()}")
            return 0
        if start.returncode != 0:
            sys.exit(f"scale_bench: the one-node cluster did not start:\n{start.stderr}")
        os.environ["SLURM_CONF"] = str(tmp / "slurm/slurm.conf")
        try:
            job = write_job(tmp, "scale", *small, frames, filt)
            t0 = time.monotonic()
            run([relcam, "run", job, "--out", tmp / "local", "--cache", tmp / "cache", "--quiet",
                 "--root", ROOT / "data"])
            local_wall = time.monotonic() - t0
            local = json.loads((tmp / "local/result.json").read_text())["figures"]
            rows = [cluster_run(relcam, job, tmp / f"t{n}", n, frames) for n in task_counts]
            # The per-frame cost of a big frame, for the projection (render + write, 3 frames).
            bjob = write_job(tmp, "big", big[0], big[1], 3, filt, movie=False)
            run([relcam, "run", bjob, "--out", tmp / "big", "--cache", tmp / "cache", "--quiet",
                 "--root", ROOT / "data"])
            bfig = json.loads((tmp / "big/result.json").read_text())["figures"]
            big_ms = (bfig["total_ms"] - bfig["table_ms"]) / 3
            big_render_ms = bfig["render_ms"] / 3
        finally:
            subprocess.run([ROOT / "scripts/slurm-local.sh", "stop", tmp / "slurm"],
                           capture_output=True)

    cpus = os.cpu_count()
    base = rows[0]["wall_s"]
    lines = [
        "# relcam cluster: strong scaling on a one-node Slurm cluster",
        "",
        f"Measured by `bench/scale_bench.py {a.build}{' --fast' if a.fast else ''}` on "
        f"this machine ({cpus} cores, one Slurm node, `scripts/slurm-local.sh`), "
        f"{time.strftime('%Y-%m-%d')}.",
        f"The job: {frames} frames, {small[0]}x{small[1]}, filter {filt}, Schwarzschild r_obs 20 -> 4 "
        "(a table per frame), PNG + EXR + movie. Wall: `relcam cluster submit --wait` from "
        "submission to the movie, including Slurm's scheduling (sched_interval=1 s) and the "
        "preparation job.",
        "",
        f"Local run (`relcam run`, no Slurm): {local_wall:.1f} s wall "
        f"({local['render_ms'] / frames:.1f} ms per frame rendering, tables "
        f"{local['table_ms'] / 1e3:.2f} s).",
        "",
        "| tasks | frames/task | wall s | speed-up | render span s | ms/frame (median) | "
        "in-task overhead ms (median) | finish ms (check + movie) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['tasks']} | {-(-frames // r['tasks'])} | {r['wall_s']:.1f} | "
            f"{base / r['wall_s']:.2f} | {r['render_span_s']:.1f} | "
            f"{r['ms_per_frame_median']:.1f} | {r['task_overhead_ms_median']:.0f} | "
            f"{r['finish_ms']:.0f} |")
    fixed_s = rows[0]["wall_s"] - rows[0]["render_span_s"] - rows[0]["finish_ms"] / 1e3
    finish_per_frame_ms = rows[-1]["finish_ms"] / frames
    lines += [
        "",
        f"ms/frame is what each task measured per frame (render and write) with one CPU per "
        f"task; with {cpus} cores, more tasks than cores share them, so the per-frame cost "
        "rises. In-task overhead: a task's time less its frames' (the panorama, the context, "
        "progress files), after the process has started. The render span runs from the first "
        "task's start to the last one's end; the rest of the wall time is Slurm's scheduling "
        "of the three dependent jobs (and of each array task as a CPU frees), process start-up "
        "and the preparation job.",
        "",
        f"## Projection: a 10,000-frame {big[0]}x{big[1]} movie",
        "",
        f"Measured here: `relcam run` renders and writes one {big[0]}x{big[1]} {filt} frame in "
        f"{big_ms:.0f} ms on this machine's {cpus} cores (render {big_render_ms:.0f} ms, the "
        "rest writing PNG + EXR). The fixed cost of a submission (scheduling, preparation, "
        f"start-up: wall less render span less finish, one task) was {fixed_s:.1f} s here; the "
        f"finish stage checks and encodes at {finish_per_frame_ms:.1f} ms per frame (at "
        f"{small[0]}x{small[1]}; the encoding grows with the frame size). Projected wall = "
        f"fixed + 10,000 x {big_ms:.0f} ms / N for N nodes like this one, each rendering at "
        "that rate (the finish stage not included):",
        "",
        "| nodes | projected wall |",
        "|---:|---:|",
    ]
    for n in [1, 4, 16, 64]:
        sec = fixed_s + 10000 * big_ms / 1e3 / n
        lines.append(f"| {n} | {sec / 3600:.2f} h ({sec:.0f} s) |")
    lines += ["", "The finish stage (checking 10,000 frames and encoding the movie) runs on one "
              "node and is not divided: at 4K it is the serial part that bounds the speed-up."]
    (out_dir / "SCALE.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
