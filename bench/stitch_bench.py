#!/usr/bin/env python3
"""relcam's rig-aware stitcher against Hugin on the same simulated captures (bench/STITCH.md).

For each capture, relcam_stitch_bench (bench/stitch_bench.cpp) renders the capture set (the
stitching tests' fixtures, with ground truth) and runs relcam's stitchCapture; then this script
drives Hugin's command-line tools on the same shots, and relcam_stitch_bench evaluates Hugin's
optimised project (yaw, pitch, roll against the truth) and panorama (PSNR against the truth).

Hugin runs, each timed step by step (wall and CPU of the child processes):
  hugin       as a user with the rig's commanded angles and the nominal field of view: pto_gen
              (rectilinear, the nominal hfov), pto_var (yaw, pitch = the commanded pan, tilt),
              cpfind --prealigned, cpclean, autooptimiser -a -m (positions, lens, photometry),
              pano_modify (equirectangular 360 x 180 at relcam's size), nona, enblend
              The anchor (pto_var --anchor) is the horizon shot nearest yaw 0.
  hugin-fullscale  the same with cpfind --fullscale (cpfind halves the images by default)
  hugin-cal   Hugin given what relcam is given: the lens (v, a, b, c, d, e) of the calibration
              refitted to Hugin's model (predicted.pto) and the start rotations of the rig
              model's prediction; cpfind --fullscale; only positions optimised (autooptimiser
              -n with y, p, r; the anchor fixed) and photometry (-m)
  hugin-cal-dense  the same with cpfind --sieve2size=10 (cpfind keeps at most 25 control
              points a pair by default: a 5 x 5 grid, one each)
  relcam+nona relcam's solved rotations (relcam-refit.pto: relcam.pto with the lens refitted,
              linked to image 0 as pto_gen links it) through Hugin's photometry
              (autooptimiser -m), nona and enblend: Hugin's blending of relcam's registration,
              and a check of the angle conventions of relcam's .pto
  relcam-pto  the same from relcam.pto exactly as calib::writePto writes it (its lens)
  (relcam-pto runs once: it shows the lens of relcam.pto, not a time)

usage: stitch_bench.py BUILD_DIR [--fast] [--runs N] [--hugin-runs-full N] [--captures small,...]
                       [--variants hugin,...] [--out DIR] [--work DIR] [--no-hugin]
                       [--report-only]
  --fast: the 320 x 240 capture only, one run, relcam and the `hugin` run (relcam alone when
  Hugin is absent).
  Writes DIR/STITCH.md and DIR/stitch.json. A STITCH.md already in DIR keeps everything after
  its discussion marker (the hand-written discussion).
"""
import argparse
import datetime
import json
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CAPTURES = {
    "small": "320 x 240, 60 deg, 38 shots, far environment; 512 x 256 panorama",
    "small-near": "320 x 240, 60 deg, 38 shots, the near room (0.5-5 m; 8 mm optical-centre "
                  "offset): parallax; 512 x 256",
    "small-sky": "320 x 240, 60 deg, 38 shots, textureless sky above pitch 50 deg; 512 x 256",
    "full": "1280 x 720, 65 deg, 48 shots, far environment; 4096 x 2048 panorama",
    "full-near": "1280 x 720, 65 deg, 48 shots, the near room; 4096 x 2048",
}
DEFAULT_CAPTURES = ["small", "small-near", "small-sky", "full"]
HUGIN_RUNS = ["hugin", "hugin-fullscale", "hugin-cal", "hugin-cal-dense"]  # timed, N runs each
# Per capture unless --variants: the ablations (hugin-fullscale, hugin-cal-dense) and relcam.pto
# as written (relcam-pto) on the 320 x 240 far capture only.
VARIANTS = {"small": ["hugin", "hugin-fullscale", "hugin-cal", "hugin-cal-dense", "relcam+nona",
                       "relcam-pto"]}
DEFAULT_VARIANTS = ["hugin", "hugin-cal", "relcam+nona"]
HUGIN_TOOLS = ["pto_gen", "pto_var", "cpfind", "cpclean", "autooptimiser", "pano_modify", "nona",
               "enblend"]
DISCUSSION_MARKER = "<!-- discussion: written by hand; stitch_bench.py keeps what follows -->"
LENS_VARS = ["v", "a", "b", "c", "d", "e", "g", "t", "Ra", "Rb", "Rc", "Rd", "Re", "Va", "Vb",
             "Vc", "Vd", "Vx", "Vy"]


def children_cpu():
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def run_step(name, cmd, cwd, log):
    """Runs one step; returns its record (wall, CPU of the child, rc, the tail of its output)."""
    t0, c0 = time.perf_counter(), children_cpu()
    p = subprocess.run(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                       errors="replace")
    rec = {"step": name, "cmd": " ".join(str(c) for c in cmd), "rc": p.returncode,
           "wall_s": time.perf_counter() - t0, "cpu_s": children_cpu() - c0}
    with open(log, "a") as f:
        f.write(f"$ {rec['cmd']}\n{p.stdout}\n[rc {p.returncode}, {rec['wall_s']:.2f} s]\n")
    if p.returncode != 0:
        rec["tail"] = p.stdout.strip().splitlines()[-5:]
    return rec


def pto_images(path):
    """(file, {var: value string}) per i-line of a .pto."""
    out = []
    for line in Path(path).read_text().splitlines():
        if not line.startswith("i "):
            continue
        m = re.search(r' n"([^"]*)"', line)
        fields = {}
        for tok in line[2:m.start() if m else None].split():
            k = re.match(r"[A-Za-z]+", tok)
            if k:
                fields[k.group(0)] = tok[k.end():]
        out.append((m.group(1) if m else "", fields))
    return out


def control_points(path):
    """Number of control points and the images that have none."""
    n, seen = 0, set()
    images = len(pto_images(path))
    for line in Path(path).read_text().splitlines():
        if line.startswith("c "):
            n += 1
            for tok in line.split()[1:3]:
                if tok[0] in "nN":
                    seen.add(int(tok[1:]))
    return n, sorted(set(range(images)) - seen)


def link_lens(src, dst):
    """relcam.pto with every image's lens and photometric response linked to image 0's (as
    pto_gen links the images of one lens), so Hugin fits one lens, not one per image."""
    lines = []
    for line in Path(src).read_text().splitlines():
        if line.startswith("i ") and lines and any(x.startswith("i ") for x in lines):
            m = re.search(r' n"', line)
            head, tail = line[:m.start()], line[m.start():]
            toks = []
            for tok in head.split():
                k = re.match(r"[A-Za-z]+", tok)
                toks.append(f"{k.group(0)}=0" if k and k.group(0) in LENS_VARS else tok)
            line = " ".join(toks) + tail
        lines.append(line)
    Path(dst).write_text("\n".join(lines) + "\n")


def hugin_run(variant, cap, cdir, rundir, bench_bin):
    """One Hugin run of `variant` on the capture in cdir; returns the steps and the evaluation."""
    rundir.mkdir(parents=True, exist_ok=True)
    log = rundir / "hugin.log"
    log.write_text("")
    info = json.loads((cdir / "bench.json").read_text())
    capture = json.loads((cdir / "capture.json").read_text())
    shots = [(cdir / s["file"]).resolve() for s in capture["shots"]]
    w = json.loads((cdir / "relcam.json").read_text())["panorama_size"]
    steps = []

    def step(name, cmd):
        if steps and steps[-1]["rc"] != 0:
            return False
        steps.append(run_step(name, cmd, rundir, log))
        return steps[-1]["rc"] == 0

    if variant in HUGIN_RUNS:
        step("pto_gen", ["pto_gen", "-o", "start.pto", "-p", "0", "-f", str(info["hfov_deg"])]
             + [str(s) for s in shots])
        # The anchor: the horizon shot nearest yaw 0 (pto_gen's default, image 0, is the nadir
        # shot, whose roll is the panorama's yaw: it let the whole panorama turn by 22.7 deg).
        anchor = min(range(len(shots)), key=lambda i: (abs(capture["shots"][i]["commanded"]
                                                           ["tilt_deg"]),
                                                       abs(capture["shots"][i]["commanded"]
                                                           ["pan_deg"])))
        if variant.startswith("hugin-cal"):
            pos = {str((cdir / Path(f).name).resolve()): (float(v["y"]), float(v["p"]),
                                                          float(v["r"]))
                   for f, v in pto_images(cdir / "predicted.pto")}
            l0 = pto_images(cdir / "predicted.pto")[0][1]
            lens = ",".join(f"{k}={l0[k]}" for k in ["v", "a", "b", "c", "d", "e"]) + ","
        else:
            pos = {str(s): (c["commanded"]["pan_deg"], c["commanded"]["tilt_deg"], 0.0)
                   for s, c in zip(shots, capture["shots"])}
            lens = ""
        if steps[-1]["rc"] == 0:
            order = [f for f, _ in pto_images(rundir / "start.pto")]
            sets = ",".join(f"y{i}={pos[f][0]:.10g},p{i}={pos[f][1]:.10g},r{i}={pos[f][2]:.10g}"
                            for i, f in enumerate(order))
            step("pto_var", ["pto_var", "--set=" + lens + sets, f"--anchor={anchor}", "-o",
                             "start.pto", "start.pto"])
        full = ["--fullscale"] if variant != "hugin" else []
        if variant == "hugin-cal-dense":
            full += ["--sieve2size=10"]
        step("cpfind", ["cpfind", "--prealigned"] + full + ["--ncores=2", "-o", "cp.pto",
                                                            "start.pto"])
        step("cpclean", ["cpclean", "-o", "clean.pto", "cp.pto"])
        if variant.startswith("hugin-cal"):
            step("pto_var --opt", ["pto_var", f"--opt=y,p,r,!y{anchor},!p{anchor},!r{anchor}",
                                   "-o", "clean.pto", "clean.pto"])
            step("autooptimiser", ["autooptimiser", "-n", "-m", "-o", "opt.pto", "clean.pto"])
        else:
            step("autooptimiser", ["autooptimiser", "-a", "-m", "-l", "-o", "opt.pto",
                                   "clean.pto"])
    else:  # relcam+nona, relcam-pto
        src = "relcam-refit.pto" if variant == "relcam+nona" else "relcam.pto"
        link_lens(cdir / src, rundir / "start.pto")
        step("autooptimiser", ["autooptimiser", "-m", "-o", "opt.pto", "start.pto"])
    step("pano_modify", ["pano_modify", "--projection=2", "--fov=360x180",
                         f"--canvas={w[0]}x{w[1]}", "--ldr-file=TIF", "--ldr-compression=NONE",
                         "-o", "final.pto", "opt.pto"])
    step("nona", ["nona", "-m", "TIFF_m", "-o", "remap", "final.pto"])
    if steps[-1]["rc"] == 0:
        remaps = sorted(str(p.name) for p in rundir.glob("remap*.tif"))
        step("enblend", ["enblend", "--wrap=horizontal", f"-f{w[0]}x{w[1]}", "-o", "pano.tif",
                         "--"] + remaps)
    rec = {"variant": variant, "capture": cap, "steps": steps,
           "wall_s": sum(s["wall_s"] for s in steps), "cpu_s": sum(s["cpu_s"] for s in steps),
           "ok": all(s["rc"] == 0 for s in steps)}
    failed = [s for s in steps if s["rc"] != 0]
    if failed:
        rec["failed"] = failed[0]["step"]
        rec["failed_tail"] = failed[0].get("tail", [])
    for name in ("clean.pto", "cp.pto"):
        if (rundir / name).exists() and variant in HUGIN_RUNS:
            n, none = control_points(rundir / name)
            rec["control_points" if name == "clean.pto" else "control_points_found"] = n
            if name == "clean.pto":
                rec["images_without_control_points"] = none
    pto = next((rundir / n for n in ("opt.pto", "clean.pto", "start.pto")
                if (rundir / n).exists()), None)
    if pto is not None:
        rec["evaluated_pto"] = pto.name
        evaluate(rec, cdir, rundir, bench_bin)
    if variant in HUGIN_RUNS:
        reorient(rec, cdir, rundir, bench_bin)
    # The remapped layers are large (48 x 4096 x 2048 at full size): drop them.
    for p in rundir.glob("remap*.tif"):
        p.unlink()
    return rec


def evaluate(rec, cdir, rundir, bench_bin):
    """relcam_stitch_bench evaluate on the run's project and panorama (and the re-oriented
    ones when they exist)."""
    pto = rundir / rec["evaluated_pto"]
    cmd = [str(bench_bin), "evaluate", str(cdir), "--pto", str(pto)]
    if (rundir / "pano.tif").exists():
        cmd += ["--pano", str(rundir / "pano.tif")]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    if p.returncode == 0:
        rec["evaluation"] = json.loads(p.stdout)
    if (rundir / "pano-reoriented.tif").exists() and (rundir / "reoriented.pto").exists():
        p = subprocess.run([str(bench_bin), "evaluate", str(cdir), "--pto",
                            str(rundir / "reoriented.pto"), "--pano",
                            str(rundir / "pano-reoriented.tif")], stdout=subprocess.PIPE,
                           text=True)
        if p.returncode == 0:
            rec["reoriented"] = json.loads(p.stdout)


def reorient(rec, cdir, rundir, bench_bin):
    """The run's panorama turned into the truth's gauge (not timed): relcam_stitch_bench
    evaluate --aligned-pto turns every image by the inverse of the common rotation, then
    pano_modify, nona, enblend as in the run. Its PSNR is the image quality a user gets after
    orienting the panorama, whatever the gauge's drift."""
    if not rec["ok"] or not (rundir / "opt.pto").exists():
        return
    w = json.loads((cdir / "relcam.json").read_text())["panorama_size"]
    log = rundir / "hugin.log"
    p = subprocess.run([str(bench_bin), "evaluate", str(cdir), "--pto", str(rundir / "opt.pto"),
                        "--aligned-pto", str(rundir / "reoriented.pto")],
                       stdout=subprocess.DEVNULL)
    if p.returncode != 0:
        return
    more = [run_step("pano_modify", ["pano_modify", "--projection=2", "--fov=360x180",
                                     f"--canvas={w[0]}x{w[1]}", "--ldr-file=TIF",
                                     "--ldr-compression=NONE", "-o", "final-reoriented.pto",
                                     "reoriented.pto"], rundir, log),
            run_step("nona", ["nona", "-m", "TIFF_m", "-o", "reoriented",
                              "final-reoriented.pto"], rundir, log)]
    remaps = sorted(str(p.name) for p in rundir.glob("reoriented[0-9]*.tif"))
    more.append(run_step("enblend", ["enblend", "--wrap=horizontal", f"-f{w[0]}x{w[1]}", "-o",
                                     "pano-reoriented.tif", "--"] + remaps, rundir, log))
    for f in rundir.glob("reoriented[0-9]*.tif"):
        f.unlink()
    if all(m["rc"] == 0 for m in more):
        evaluate(rec, cdir, rundir, bench_bin)


def median_run(runs):
    """The run whose aligned mean rotation error is the median (the lower middle of an even
    count); the first run when none was evaluated."""
    scored = [(r["evaluation"]["rotation"]["aligned_mean_deg"], k) for k, r in enumerate(runs)
              if "rotation" in r.get("evaluation", {})]
    if not scored:
        return 0
    scored.sort()
    return scored[(len(scored) - 1) // 2][1]


def fmt_rot(r, key_mean, key_max):
    return f"{r[key_mean]:.4f} / {r[key_max]:.4f}"


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def machine():
    model = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def tool_versions():
    out = {}
    for cmd, name in ((["cpfind", "--version"], "hugin"), (["enblend", "--version"], "enblend")):
        try:
            p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            out[name] = p.stdout.strip().splitlines()[0]
        except (OSError, IndexError):
            pass
    return out


def rows_for(cap, result):
    """Table rows of one capture."""
    rows = []
    rel = result["relcam"]
    rr, pp = rel["rotation"], rel["panorama"]
    walls = [r["wall_s"] for r in rel["runs"]]
    cpus = [r["cpu_s"] for r in rel["runs"]]
    n = len(walls)
    rows.append([cap, "relcam", fmt_rot(rr, "mean_deg", "max_deg"),
                 fmt_rot(rr, "aligned_mean_deg", "aligned_max_deg"), f"{rr['common_deg']:.4f}",
                 f"{pp['psnr_db']:.2f}", f"{pp['coverage_percent']:.3f}",
                 f"{median(walls):.1f}" + (f" (median of {n})" if n > 1 else ""),
                 f"{median(cpus):.1f}"])
    pr = rel["prediction"]
    rows.append([cap, "rig model prediction (no images)", fmt_rot(pr, "mean_deg", "max_deg"),
                 fmt_rot(pr, "aligned_mean_deg", "aligned_max_deg"), f"{pr['common_deg']:.4f}",
                 "", "", "", ""])
    for variant, runs in result.get("hugin", {}).items():
        k = median_run(runs)
        first = runs[k]
        ev = first.get("evaluation", {})
        walls = [r["wall_s"] for r in runs if r["ok"]]
        cpus = [r["cpu_s"] for r in runs if r["ok"]]
        name = {"hugin": "Hugin (nominal lens, commanded angles)",
                "hugin-fullscale": "the same, cpfind --fullscale",
                "hugin-cal": "Hugin (calibrated lens, predicted start, --fullscale)",
                "hugin-cal-dense": "the same, cpfind --sieve2size=10 (up to 250 points a pair)",
                "relcam+nona": "relcam rotations, Hugin photometry + nona + enblend",
                "relcam-pto": "the same from relcam.pto as written (its lens)"}[variant]
        if not first["ok"]:
            name += f" — failed at {first['failed']}"
        if len(runs) > 1:
            name += f" [run {k + 1} of {len(runs)}]"
        rot = ev.get("rotation")
        pan = ev.get("panorama")
        reo = first.get("reoriented", {}).get("panorama")
        rows.append([cap, name,
                     fmt_rot(rot, "mean_deg", "max_deg") if rot else "—",
                     fmt_rot(rot, "aligned_mean_deg", "aligned_max_deg") if rot else "—",
                     f"{rot['common_deg']:.4f}" if rot else "—",
                     (f"{pan['psnr_db']:.2f}" + (f" / {reo['psnr_db']:.2f}" if reo else ""))
                     if pan else "—",
                     f"{pan['coverage_percent']:.3f}" if pan else "—",
                     (f"{median(walls):.1f}" + (f" (median of {len(walls)})"
                                                if len(walls) > 1 else "")) if walls else "—",
                     f"{median(cpus):.1f}" if cpus else "—"])
    return rows


def step_table(results):
    out = ["| capture | run | " + " | ".join(["step", "wall s", "CPU s"]) + " |",
           "|---|---|---|---:|---:|"]
    for cap, res in results.items():
        for variant, runs in res.get("hugin", {}).items():
            for s in runs[median_run(runs)]["steps"]:
                out.append(f"| {cap} | {variant} | {s['step']} | {s['wall_s']:.2f} | "
                           f"{s['cpu_s']:.2f} |")
        t = res["relcam"]["runs"][0]["timings_s"]
        for k in ("load", "features", "matching", "adjust", "photometric", "blend"):
            out.append(f"| {cap} | relcam | {k} | {t[k]:.2f} | |")
    return "\n".join(out)


def hugin_details(results):
    out = []
    for cap, res in results.items():
        for variant, runs in res.get("hugin", {}).items():
            r = runs[median_run(runs)]
            ev = r.get("evaluation", {})
            bits = []
            if "control_points" in r:
                bits.append(f"{r.get('control_points_found', '?')} control points found, "
                            f"{r['control_points']} after cpclean")
                if r.get("images_without_control_points"):
                    bits.append("images without control points: " +
                                ", ".join(map(str, r["images_without_control_points"])))
            cpt = ev.get("control_points")
            if cpt and cpt.get("count"):
                bits.append(f"against the truth: control points' median {cpt['median_px']:.2f} "
                            f"px, {cpt['above_2px']} above 2 px, {cpt['above_10px']} above 10 px")
            if ev.get("lens"):
                bits.append("lens " + ", ".join(f"{k} {v:.6g}" for k, v in ev["lens"].items()))
            if not r["ok"]:
                bits.append(f"**{r['failed']} failed** ({' / '.join(r['failed_tail'])})")
            spread = [x.get("evaluation", {}).get("rotation", {}).get("aligned_mean_deg")
                      for x in runs]
            spread = [x for x in spread if x is not None]
            if len(spread) > 1:
                bits.append("aligned mean over runs " + ", ".join(f"{x:.4f}" for x in spread))
            psnrs = [x.get("evaluation", {}).get("panorama", {}).get("psnr_db") for x in runs]
            psnrs = [x for x in psnrs if x is not None]
            if len(psnrs) > 1:
                bits.append("PSNR over runs " + ", ".join(f"{x:.2f}" for x in psnrs))
            cp = [x["control_points"] for x in runs if "control_points" in x]
            if len(cp) > 1:
                bits.append("control points after cpclean over runs " + ", ".join(map(str, cp)))
            out.append(f"- {cap}, {variant}: " + "; ".join(bits))
    return "\n".join(out)


def write_report(out_dir, results, meta):
    head = ["| capture | tool | rotation error mean / max (deg) | common rotation removed: "
            "mean / max (deg) | common rotation (deg) | PSNR (dB; Hugin: as produced / re-oriented) | "
            "coverage (%) | wall (s) | "
            "CPU (s) |",
            "|---|---|---|---|---:|---:|---:|---:|---:|"]
    rows = []
    for cap, res in results.items():
        rows += ["| " + " | ".join(r) + " |" for r in rows_for(cap, res)]
    caps = "\n".join(f"- **{c}**: {CAPTURES[c]}" for c in results)
    rel = {c: r["relcam"] for c, r in results.items()}
    notes = "\n".join(
        f"- {c}: relcam residual RMS {r['rms_px']:.3f} px over {r['observations']} observations, "
        f"{r['pairs']} pairs, {r['shots_placed_by_prior']} shots placed by the prior; parallax "
        f"median {r['parallax_median_px']:.3f} px, max {r['parallax_max_px']:.2f} px"
        + (f"; diagnostics: {'; '.join(r['diagnostics'])}" if r["diagnostics"] else "")
        + (f"; relcam.pto's lens (calib::writePto: v {r['hugin_lens_written']['v']:.4g}) "
           f"against the calibration's: {r['hugin_lens_written']['max_px']:.1f} px max, "
           f"{r['hugin_lens_written']['rms_px']:.2f} px RMS; refitted with v free (v "
           f"{r['hugin_lens_refit']['v']:.4f}): {r['hugin_lens_refit']['max_px']:.3f} px max"
           if "hugin_lens_written" in r else "")
        for c, r in rel.items())
    text = f"""# Stitching: relcam against Hugin

Generated by `{meta['command']}` on {meta['date']}.
Machine: {meta['machine']} (a shared VM: another build ran at times, load average
{meta['load_start']} at the start and {meta['load_end']} at the end, so wall times are noisy;
CPU time, summed over threads and child processes, is the steadier figure). Tools:
{', '.join(f'{k}: {v}' for k, v in meta['tools'].items()) or 'Hugin not run'}.
Wall times are the median of the runs (the count is in the wall column: {meta['runs']} per tool
and capture, Hugin {meta.get('hugin_runs_full', 1)} on the 1280 x 720 captures; relcam.pto as written
once). relcam is deterministic; Hugin is not (cpfind's and cpclean's random samples): its
accuracy columns are from the run with the median aligned mean error (named in the row), the
spread over runs is listed below.

## Captures

Simulated by the stitching tests' fixtures (`tests/calib/stitch_fixtures.h`): a procedural far
environment (multi-octave value noise) rendered through the true lens (k1 -0.18, k2 0.04, p1,
p2, cos^4 vignetting, sensor noise, 8-bit sRGB PNG) and head (8 mm optical-centre offset, axis
errors, camera mount 0.3 / -0.2 / 0.5 deg), the head's true angles 0.02 deg (sigma per axis)
off the commanded ones; 25 % overlap. relcam is given the true model as its calibration.

{caps}

## Results

{chr(10).join(head + rows)}

- *rotation error*: angle between each shot's estimated and true camera rotation (every
  recorded shot), mean and max over shots. *Common rotation removed*: the same after removing
  the rotation G of the whole panorama (the Karcher mean of the world-frame errors R_est
  R_true^T, started from their chordal mean): the registration's own error, what seams show.
  For images of a far scene G is a gauge freedom: relcam pins it with the priors on the
  commanded angles, Hugin with its anchor image (here the horizon shot nearest yaw 0), held at
  its start position except for its roll, which autooptimiser frees; the user run then levels
  the panorama (`-l`).
- *PSNR*: of the covered pixels against the truth (the radiance seen from the head's origin:
  the far environment, or the near room), weighted by solid angle, peak 1 in linear units;
  Hugin's 8-bit enblend TIFF is decoded as sRGB. *Coverage*: covered fraction of the sphere.
- *Rig model prediction*: the rotations relcam starts from (commanded angles through the
  calibrated head), no images used.
- *wall*: relcam's `stitchCapture` (read, SIFT, matching, adjustment, photometry, blend) with 2
  threads; Hugin's steps from `pto_gen` to `enblend` (each as run below, with 2 cores).

{notes}

Hugin, the run in the table:

{hugin_details(results) or '- Hugin not run'}

Per step (the run in the table; relcam's first run):

{step_table(results)}

## Commands

Reproduce everything (about {meta['minutes']:.0f} minutes here):

    sudo apt-get install -y hugin-tools enblend      # or: scripts/install-deps.sh --bench
    cmake -S . -B build/h2 -G Ninja -DCMAKE_BUILD_TYPE=Release -DRELCAM_WERROR=ON
    cmake --build build/h2 -j2 --target relcam_stitch_bench
    {meta['command']}

The fast form (the 320 x 240 capture, one run; relcam alone when Hugin is absent):

    python3 bench/stitch_bench.py build/dev --fast --out build/dev/bench-fast

Hugin's steps per run (in the run's directory; `SHOTS` the capture's PNGs, `HFOV` the nominal
field of view, `K` the anchor: the horizon shot nearest yaw 0, `W`x`H` relcam's panorama
size):

    # hugin: a user with the commanded angles and the nominal lens
    pto_gen -o start.pto -p 0 -f HFOV SHOTS
    pto_var --set=y0=PAN0,p0=TILT0,r0=0,y1=... --anchor=K -o start.pto start.pto
    cpfind --prealigned --ncores=2 -o cp.pto start.pto     # hugin-fullscale: --fullscale
    cpclean -o clean.pto cp.pto
    autooptimiser -a -m -l -o opt.pto clean.pto
    # hugin-cal: relcam's calibrated lens refitted to Hugin's model (predicted.pto, v free) and
    # the rig model's predicted rotations; positions only
    pto_gen -o start.pto -p 0 -f HFOV SHOTS
    pto_var --set=v=V,a=A,b=B,c=C,d=D,e=E,y0=Y0,p0=P0,r0=R0,... --anchor=K -o start.pto start.pto
    cpfind --prealigned --fullscale --ncores=2 -o cp.pto start.pto  # -dense: --sieve2size=10
    cpclean -o clean.pto cp.pto
    pto_var --opt=y,p,r,!yK,!pK,!rK -o clean.pto clean.pto
    autooptimiser -n -m -o opt.pto clean.pto
    # relcam+nona: relcam-refit.pto (relcam-pto: relcam.pto), every image's lens linked to
    # image 0's (v=0 a=0 ...), photometry only
    autooptimiser -m -o opt.pto start.pto
    # all: the output and the blend
    pano_modify --projection=2 --fov=360x180 --canvas=WxH --ldr-file=TIF --ldr-compression=NONE -o final.pto opt.pto
    nona -m TIFF_m -o remap final.pto
    enblend --wrap=horizontal -fWxH -o pano.tif -- remap*.tif
    relcam_stitch_bench evaluate CAPTURE_DIR --pto opt.pto --pano pano.tif
    # re-oriented (not timed): every image turned by the inverse of the common rotation
    relcam_stitch_bench evaluate CAPTURE_DIR --pto opt.pto --aligned-pto reoriented.pto
    pano_modify ... -o final-reoriented.pto reoriented.pto; nona ...; enblend ... -o pano-reoriented.tif

`relcam_stitch_bench capture NAME --out DIR --runs N` writes the capture and runs relcam
(`relcam.json`, `relcam.pto`, `relcam-refit.pto`, `predicted.pto`; `--panoramas 1` adds
relcam's panorama and the truth as EXR). `python3 bench/stitch_bench.py build/h2 --report-only
--out bench` rewrites this file from `stitch.json` (evaluating Hugin's runs again where the work
directory is kept).

With `--work DIR` the captures and each run's directory stay (`hugin.log` there has every
command and its output).

## Discussion

{DISCUSSION_MARKER}
"""
    path = Path(out_dir) / "STITCH.md"
    kept = ""
    if path.exists():
        old = path.read_text()
        if DISCUSSION_MARKER in old:
            kept = old.split(DISCUSSION_MARKER, 1)[1].lstrip("\n")
    path.write_text(text + ("\n" + kept if kept else ""))
    (Path(out_dir) / "stitch.json").write_text(json.dumps({"meta": meta,
                                                           "results": compact(results)},
                                                          separators=(",", ":")) + "\n")


def compact(x):
    """The results without per-shot lists and with long command lines cut (stitch.json)."""
    if isinstance(x, dict):
        return {k: (v[:160] + " ..." if k == "cmd" and len(v) > 160 else compact(v))
                for k, v in x.items() if k not in ("files", "aligned_deg_per_shot")}
    if isinstance(x, list):
        return [compact(v) for v in x]
    return x


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("build")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--runs", type=int, default=3, help="runs per tool (default 3)")
    ap.add_argument("--hugin-runs-full", type=int, default=1,
                    help="Hugin's runs on the 1280 x 720 captures (default 1: about 15-25 "
                    "minutes each on 2 cores)")
    ap.add_argument("--captures", default=",".join(DEFAULT_CAPTURES))
    ap.add_argument("--variants", default=None,
                    help="comma-separated; default: " + ",".join(VARIANTS["small"]) +
                    " on small, " + ",".join(DEFAULT_VARIANTS) + " elsewhere")
    ap.add_argument("--out", default="bench")
    ap.add_argument("--work", default=None,
                    help="keep the captures and Hugin's runs here (default: a temporary "
                    "directory, removed at the end)")
    ap.add_argument("--no-hugin", action="store_true")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite OUT/STITCH.md from OUT/stitch.json; where the work directory "
                    "is kept, evaluate Hugin's runs again and re-orient the table's runs where "
                    "that was not done")
    a = ap.parse_args()
    captures = ["small"] if a.fast else a.captures.split(",")
    runs = 1 if a.fast else a.runs
    for c in captures:
        if c not in CAPTURES:
            ap.error(f"unknown capture {c}")
    bench_bin = Path(a.build) / "bench" / "relcam_stitch_bench"
    if not bench_bin.exists():
        sys.exit(f"{bench_bin}: not built (cmake --build {a.build} --target relcam_stitch_bench)")
    if a.report_only:
        saved = json.loads((Path(a.out) / "stitch.json").read_text())
        meta, results = saved["meta"], saved["results"]
        for cap, res in results.items():
            cdir = Path(meta["work"]) / cap
            for variant, runs in res.get("hugin", {}).items():
                for j, rec in enumerate(runs):  # evaluate again (a newer evaluate's figures)
                    rundir = cdir / f"{variant}-{j + 1}"
                    if rundir.exists() and "evaluated_pto" in rec:
                        evaluate(rec, cdir, rundir, bench_bin)
                k = median_run(runs)
                rundir = cdir / f"{variant}-{k + 1}"
                if variant in HUGIN_RUNS and "reoriented" not in runs[k] and rundir.exists():
                    print(f"== {cap}: {variant}, run {k + 1}: re-orienting", file=sys.stderr)
                    reorient(runs[k], cdir, rundir, bench_bin)
        write_report(a.out, results, meta)
        return
    missing = [t for t in HUGIN_TOOLS if shutil.which(t) is None]
    use_hugin = not a.no_hugin and not missing
    if missing and not a.no_hugin:
        print(f"stitch_bench: Hugin tools missing ({', '.join(missing)}): relcam only",
              file=sys.stderr)
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="relcam-stitch-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    Path(a.out).mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    meta = {"command": "python3 bench/stitch_bench.py " + " ".join(sys.argv[1:]),
            "date": datetime.date.today().isoformat(), "machine": machine(),
            "load_start": "%.1f" % os.getloadavg()[0], "runs": runs,
            "hugin_runs_full": min(runs, a.hugin_runs_full),
            "tools": tool_versions() if use_hugin else {}, "work": str(work)}
    results = {}
    for cap in captures:
        cdir = work / cap
        print(f"== {cap}: capture and relcam ({runs} run(s))", file=sys.stderr, flush=True)
        p = subprocess.run([str(bench_bin), "capture", cap, "--out", str(cdir), "--runs",
                            str(runs)], stdout=subprocess.PIPE, text=True)
        if p.returncode != 0:
            sys.exit(f"stitch_bench: relcam_stitch_bench capture {cap} failed ({p.returncode})")
        results[cap] = {"relcam": json.loads(p.stdout)}
        if not use_hugin:
            continue
        results[cap]["hugin"] = {}
        variants = (a.variants.split(",") if a.variants else ["hugin"] if a.fast
                    else VARIANTS.get(cap, DEFAULT_VARIANTS))
        for variant in variants:
            recs = []
            n = (min(runs, a.hugin_runs_full) if cap.startswith("full") else runs)
            for k in range(1 if variant == "relcam-pto" else n):
                print(f"== {cap}: {variant}, run {k + 1}", file=sys.stderr, flush=True)
                rec = hugin_run(variant, cap, cdir, cdir / f"{variant}-{k + 1}", bench_bin)
                ev = rec.get("evaluation", {})
                rot, pan = ev.get("rotation", {}), ev.get("panorama", {})
                print(f"   {'ok' if rec['ok'] else 'failed at ' + rec['failed']}: "
                      f"{rec['wall_s']:.1f} s; aligned mean "
                      f"{rot.get('aligned_mean_deg', float('nan')):.4f} deg; PSNR "
                      f"{pan.get('psnr_db', float('nan')):.2f} dB", file=sys.stderr, flush=True)
                recs.append(rec)
                if not rec["ok"] and rec.get("failed") not in ("enblend", "nona"):
                    break  # a registration failure repeats: report it once
            results[cap]["hugin"][variant] = recs
    meta["load_end"] = "%.1f" % os.getloadavg()[0]
    meta["minutes"] = (time.perf_counter() - t_start) / 60
    write_report(a.out, results, meta)
    if not a.work:
        shutil.rmtree(work, ignore_errors=True)
    print(f"stitch_bench: wrote {Path(a.out) / 'STITCH.md'}", file=sys.stderr)


if __name__ == "__main__":
    main()
