#!/usr/bin/env python3
"""Runs rayslam-demo over every real trajectory of ../shared/data/trajectories (and the synthetic circuit) at a
stride and at multiples of it, and reports per run: frames, lost frames, lost runs and the longest one,
relocalisations, keyframes, the ATE over the tracked frames and over all frames with the lost ones counted (each lost
frame holds the last pose before it: report.json's ate_held_m), the tracked share of the frames and of the path.

    scripts/trajectory_sweep.py --demo build/bin/rayslam-demo [--width 128 --height 96] [--stride 10]
        [--multiples 1,2] [--frames 600] [--window 16] [--jobs 2] [--only NAME,...] [--json OUT.json]
        [--markdown OUT.md] [--check] [--max-lost-run 10] [-- DEMO_ARGS...]

With --check the exit status is 1 when a run at the first multiple ends lost, or a run at a later multiple took
more than --max-lost-run frames to relocalise after a lost frame's view came to overlap a keyframe made before the
loss by half of the view or more (ground truth: report.json's lost_run_log, synth/overlap.hpp). A loss whose view
never overlaps what was mapped (a car turning into a new street at 20 m a frame) cannot be relocalised and is not
counted; the table shows every loss, overlapping or not. Trajectories whose file is absent are skipped (said on
stderr); with none present the sweep runs the synthetic circuit alone. The table goes to stdout (Markdown).
"""
import argparse
import concurrent.futures
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "..", "shared", "data", "trajectories")

# name, path under DATA (None: a synthetic trajectory named by the demo), extra demo arguments
TRAJECTORIES = [
    ("fr1_xyz", "tum_rgbd/fr1_xyz_groundtruth.txt", []),
    ("fr2_desk", "tum_rgbd/fr2_desk_groundtruth.txt", []),
    ("MH_01", "euroc/droid_slam_20hz/MH_01_easy.txt", []),
    ("MH_02", "euroc/droid_slam_20hz/MH_02_easy.txt", []),
    ("MH_03", "euroc/droid_slam_20hz/MH_03_medium.txt", []),
    ("MH_04", "euroc/droid_slam_20hz/MH_04_difficult.txt", []),
    ("MH_05", "euroc/droid_slam_20hz/MH_05_difficult.txt", []),
    ("V1_01", "euroc/droid_slam_20hz/V1_01_easy.txt", []),
    ("V1_02", "euroc/droid_slam_20hz/V1_02_medium.txt", []),
    ("V1_03", "euroc/droid_slam_20hz/V1_03_difficult.txt", []),
    ("KITTI_00", "kitti/KITTI_00_gt.txt", ["--format", "kitti"]),
    ("circuit", None, []),
]


def run_one(demo, name, path, extra, stride, args):
    with tempfile.TemporaryDirectory(prefix="rayslam-sweep-") as out:
        traj = os.path.join(DATA, path) if path else "synthetic:circuit"
        cmd = [demo, "--trajectory", traj, "--stride", str(stride), "--frames", str(args.frames),
               "--width", str(args.width), "--height", str(args.height), "--window", str(args.window),
               "--out", out] + extra + args.demo_args
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True)
        line = p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "{}"
        try:
            summary = json.loads(line)
        except ValueError:
            summary = {"status": "error", "error": "no JSON line"}
        if p.returncode not in (0, 2) or summary.get("status") == "error":
            return {"name": name, "stride": stride, "status": "error", "exit": p.returncode,
                    "error": summary.get("error", p.stderr[-500:])}
        with open(os.path.join(out, "report.json")) as f:
            report = json.load(f)
    frames = report["frames"]
    return {
        "name": name, "stride": stride, "status": report["status"], "exit": p.returncode,
        "frames": frames, "lost_frames": report["lost_frames"], "lost_runs": report["lost_runs"],
        "longest_lost_run": report["longest_lost_run"], "reloc_count": report["reloc_count"],
        "overlapping_lost_runs": report["overlapping_lost_runs"], "max_reloc_delay": report["max_reloc_delay"],
        "keyframes": report["keyframes"], "ate_all_m": report["ate_all_m"], "ate_held_m": report["ate_held_m"],
        "ate_pairs": report["ate_pairs"], "tracked_fraction": report["tracked_fraction"],
        "path_length_m": report["path_length_m"], "tracked_path_length_m": report["tracked_path_length_m"],
        "wall_s": summary.get("wall_s"),
    }


def fmt(v, spec):
    return "–" if v is None else format(v, spec)


def write_atomically(path, text):
    """Writes the file the user named through a temporary file beside it and a rename."""
    tmp = "%s.tmp.%d" % (path, os.getpid())
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def markdown(rows):
    out = ["| trajectory | stride | frames | lost | lost runs (longest) | overlapping (max delay) | relocs | keyframes | "
           "ATE tracked (m) | ATE all, lost held (m) | tracked frames | tracked path | status | wall (s) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["status"] == "error":
            out.append("| %s | %d | error: %s |" % (r["name"], r["stride"], r["error"].replace("|", "/")))
            continue
        share = r["tracked_path_length_m"] / r["path_length_m"] if r["path_length_m"] > 0 else 1.0
        out.append("| %s | %d | %d | %d | %d (%d) | %d (%d) | %d | %d | %s | %s | %.1f %% | %.1f %% of %.1f m | %s | %s |" % (
            r["name"], r["stride"], r["frames"], r["lost_frames"], r["lost_runs"], r["longest_lost_run"],
            r["overlapping_lost_runs"], r["max_reloc_delay"], r["reloc_count"], r["keyframes"],
            fmt(r["ate_all_m"], ".4f"), fmt(r["ate_held_m"], ".4f"),
            100 * r["tracked_fraction"], 100 * share, r["path_length_m"], r["status"], fmt(r["wall_s"], ".0f")))
    return "\n".join(out) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demo", required=True)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=96)
    ap.add_argument("--stride", type=int, default=10)
    ap.add_argument("--multiples", default="1,2")
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", default="")
    ap.add_argument("--json")
    ap.add_argument("--markdown")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--max-lost-run", type=int, default=10)
    ap.add_argument("--known-failure", action="append", default=[], metavar="NAME:STRIDE",
                    help="a run whose --check failure is known and reported (bench/RESULTS.md) but does not fail")
    ap.add_argument("--window", type=int, default=16,
                    help="the demo's --window (the windowed backend bounds a long run's cost; 0: the full backend)")
    ap.add_argument("demo_args", nargs="*")
    args = ap.parse_args()
    multiples = [int(m) for m in args.multiples.split(",") if m]
    only = set(n for n in args.only.split(",") if n)
    todo = []
    for name, path, extra in TRAJECTORIES:
        if only and name not in only:
            continue
        if path and not os.path.exists(os.path.join(DATA, path)):
            print("trajectory_sweep: %s is absent: skipped" % os.path.join(DATA, path), file=sys.stderr)
            continue
        for m in multiples:
            todo.append((name, path, extra, args.stride * m))
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        futures = [ex.submit(run_one, args.demo, n, p, e, s, args) for n, p, e, s in todo]
        rows = []
        for f in futures:
            rows.append(f.result())
            r = rows[-1]
            print("trajectory_sweep: %s stride %d: %s" % (r["name"], r["stride"], r["status"]), file=sys.stderr)
    table = markdown(rows)
    sys.stdout.write(table)
    if args.markdown:
        write_atomically(args.markdown, table)
    if args.json:
        write_atomically(args.json, json.dumps(rows, indent=1))
    if not args.check:
        return 0
    bad = []
    for r in rows:
        first = r["stride"] == args.stride * multiples[0]
        key = "%s:%d" % (r["name"], r["stride"])
        if r["status"] == "error":
            bad.append(("%s stride %d: %s" % (r["name"], r["stride"], r["error"]), key))
        elif first and r["status"] == "lost":
            bad.append(("%s stride %d ends lost" % (r["name"], r["stride"]), key))
        elif not first and r["max_reloc_delay"] > args.max_lost_run:
            bad.append(("%s stride %d relocalised %d frames after its view overlapped a keyframe" %
                        (r["name"], r["stride"], r["max_reloc_delay"]), key))
    known = set(args.known_failure)
    failed = False
    for b, key in bad:
        print("trajectory_sweep: %s: %s" % ("known failure" if key in known else "FAIL", b), file=sys.stderr)
        failed = failed or key not in known
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
