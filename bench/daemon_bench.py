#!/usr/bin/env python3
"""relcamd's overheads, measured on this machine (bench/DAEMON.md).

  startup:  exec to READY=1 on a NOTIFY_SOCKET (median of N starts)
  idle:     relcamd's CPU time over a few idle seconds (utime + stime from /proc)
  queue:    50 small render jobs dropped into the spool at once; wall time until all are done,
            against the sum of the renders' own time (the worker's render_ms) and of the jobs'
            whole time in the worker (total_ms: panorama load, tables, frames, writes)

usage: daemon_bench.py BUILD_DIR [--fast] [--out DIR]
"""
import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time

JOB = """version: 1
name: q{n:03d}
panorama: panoramas/city.exr
render:
  metric: {{kind: schwarzschild, r_obs: {r}}}
  axis: {{yaw: 180}}
  camera: {{width: 160, height: 90, fov_deg: 90}}
outputs: {{png: true}}
"""


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def start(build, config, notify_path=None):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NOTIFY_SOCKET", "WATCHDOG_"))}
    if notify_path:
        env["NOTIFY_SOCKET"] = notify_path
    return subprocess.Popen([os.path.join(build, "relcamd"), "--config", config],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build")
    ap.add_argument("--fast", action="store_true", help="3 starts, 2 s idle, 5 jobs")
    ap.add_argument("--out", default=None, help="write DAEMON.md and daemon.json here")
    a = ap.parse_args()
    starts, idle_s, jobs = (3, 2.0, 5) if a.fast else (21, 5.0, 50)
    data = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data")
    tmp = tempfile.mkdtemp(prefix="relcamd-bench-")
    config = os.path.join(tmp, "relcamd.yaml")
    with open(config, "w") as f:
        f.write(f"state_dir: {tmp}/state\ninput_roots: [{os.path.abspath(data)}]\nthreads: 0\n")

    # Startup to READY=1.
    ready_ms = []
    sock_path = os.path.join(tmp, "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(sock_path)
    sock.settimeout(10)
    for _ in range(starts):
        t0 = time.perf_counter()
        p = start(a.build, config, sock_path)
        while True:
            msg = sock.recv(4096).decode()
            if "READY=1" in msg:
                ready_ms.append((time.perf_counter() - t0) * 1e3)
                break
        p.terminate()
        p.wait(10)
        try:
            while True:
                sock.setblocking(False)
                sock.recv(4096)
        except BlockingIOError:
            pass
        sock.setblocking(True)
        sock.settimeout(10)

    # Idle CPU, with the worker started and waiting.
    p = start(a.build, config)
    time.sleep(1.0)
    c0 = cpu_seconds(p.pid)
    time.sleep(idle_s)
    idle_cpu = cpu_seconds(p.pid) - c0

    # A queue of small render jobs, dropped in at once (as `relcam submit` does: tmp/ + rename).
    spool = os.path.join(tmp, "state", "spool")
    t0 = time.perf_counter()
    ids = []
    for n in range(jobs):
        jid = f"20990101T000000{n:03d}-000000-q{n:03d}"
        path = os.path.join(spool, "tmp", jid + ".yaml")
        with open(path, "w") as f:
            f.write(JOB.format(n=n, r=6.0 + 0.1 * n))
        os.rename(path, os.path.join(spool, "new", jid + ".yaml"))
        ids.append(jid)
    done = os.path.join(spool, "done")
    while sum(os.path.exists(os.path.join(done, i + ".result.json")) for i in ids) < jobs:
        if any(os.path.exists(os.path.join(spool, "failed", i + ".result.json")) for i in ids):
            sys.exit("a bench job failed: see " + os.path.join(spool, "failed"))
        time.sleep(0.005)
    wall_ms = (time.perf_counter() - t0) * 1e3
    p.terminate()
    p.wait(30)
    render_ms = total_ms = 0.0
    for i in ids:
        with open(os.path.join(done, i + ".result.json")) as f:
            fig = json.load(f)["figures"]
        render_ms += fig["render_ms"]
        total_ms += fig["total_ms"]
    res = {
        "ready_ms_median": statistics.median(ready_ms),
        "ready_ms_max": max(ready_ms),
        "starts": starts,
        "idle_cpu_s": idle_cpu,
        "idle_s": idle_s,
        "jobs": jobs,
        "queue_wall_ms": wall_ms,
        "per_job_ms": wall_ms / jobs,
        "per_job_render_ms": render_ms / jobs,
        "per_job_worker_ms": total_ms / jobs,
        "overhead_beyond_render_ms": (wall_ms - render_ms) / jobs,
        "overhead_beyond_worker_ms": (wall_ms - total_ms) / jobs,
    }
    print(json.dumps(res, indent=2))
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "daemon.json"), "w") as f:
            json.dump(res, f, indent=2)
        cpu = open("/proc/cpuinfo").read().split("model name")[1].split("\n")[0].strip(" \t:")
        with open(os.path.join(a.out, "DAEMON.md"), "w") as f:
            f.write(f"""# relcamd overheads

Measured by `bench/daemon_bench.py {os.path.relpath(a.build)}{' --fast' if a.fast else ''}` on {cpu}, {os.cpu_count()} cores
(a shared VM: compare within one run). Targets (issue 6): READY within 100 ms of start, idle CPU
about 0, per-job overhead at most 50 ms beyond the render itself over a queue of 50 small jobs.

| figure | measured | target |
|---|---|---|
| exec to READY=1, median of {starts} starts | {res['ready_ms_median']:.1f} ms (max {res['ready_ms_max']:.1f}) | <= 100 ms |
| relcamd CPU while idle for {idle_s:.0f} s | {idle_cpu * 1e3:.0f} ms | about 0 |
| {jobs} jobs (1 frame 160x90, Schwarzschild, city.exr): wall per job | {res['per_job_ms']:.1f} ms | |
| of which the render itself (table + frame) | {res['per_job_render_ms']:.1f} ms | |
| of which in the worker (panorama load, renderer set-up, render, PNG write, checkpoints) | {res['per_job_worker_ms']:.1f} ms | |
| per-job overhead beyond the render | {res['overhead_beyond_render_ms']:.1f} ms | <= 50 ms |
| per-job overhead of relcamd beyond the worker's time (spool, claim, IPC, state, result) | {res['overhead_beyond_worker_ms']:.1f} ms | |
""")


if __name__ == "__main__":
    main()
