#!/usr/bin/env python3
"""The program matrix: rayslam-pgo, rayslam-ate and rayslam-demo on mutated inputs, as a careless user would run them.

Every case checks the exit code, that the last stdout line is one JSON object a strict parser accepts (no NaN or
Infinity), its status, and the files: written and valid, or untouched. The mutations: overflowing and garbage numbers,
a UTF-8 BOM, pipes (stdin) and FIFOs, a missing or unwritable --out, a full device (/dev/full), a file-size limit
(ulimit -f: the write fails with EFBIG, or the process is killed by SIGXFSZ mid-write), a disconnected graph, a
stationary ground truth, an ambiguous format, a lost run.

  program_matrix.py BIN_DIR DATA_DIR WORK_DIR --list          names of the cases
  program_matrix.py BIN_DIR DATA_DIR WORK_DIR --case NAME     runs one (exit 0: passed)
"""
import json
import os
import shutil
import subprocess
import sys
import threading

BIN, DATA, WORK = sys.argv[1], sys.argv[2], sys.argv[3]
PGO, ATE, DEMO = (os.path.join(BIN, p) for p in ("rayslam-pgo", "rayslam-ate", "rayslam-demo"))
TINY = os.path.join(DATA, "posegraph", "tinyGrid3D.g2o")
GARAGE = os.path.join(DATA, "posegraph", "parking-garage.g2o")
GT = os.path.join(DATA, "trajectories", "tum_rgbd", "fr1_xyz_groundtruth.txt")
EST = os.path.join(DATA, "trajectories", "tum_rgbd", "estimates_evo", "freiburg1_xyz-rgbdslam.txt")
# Three vertices, one edge 0-1: vertex 2 is an island (disconnected, ungauged).
ISLAND_GRAPH = ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\nVERTEX_SE3:QUAT 2 2 0 0 0 0 0 1\n"
                "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n")
DEMO_SMALL = ["--frames", "8", "--width", "64", "--height", "48", "--noise", "none"]
CASES = {}


class Skip(Exception):
    pass


def case(fn):
    CASES[fn.__name__] = fn
    return fn


def strict_json(line):
    def no_constant(c):
        raise ValueError("non-JSON constant " + c)
    return json.loads(line, parse_constant=no_constant)


def run(args, exit_code, status=None, stdin=None, shell=False, cwd=None):
    """Runs a program; checks its exit code and its last stdout line (JSON, with `status`); returns the object."""
    p = subprocess.run(args, input=stdin, capture_output=True, shell=shell, cwd=cwd, timeout=300,
                       executable="/bin/bash" if shell else None)
    out = p.stdout.decode(errors="replace").strip().splitlines()
    where = f"{args}\nexit {p.returncode}\nstderr:\n{p.stderr.decode(errors='replace')[-2000:]}\nstdout:\n{out[-3:]}"
    assert p.returncode == exit_code, f"expected exit {exit_code}: {where}"
    if status is None:
        return None
    assert len(out) == 1, f"stdout must hold the JSON line alone (no library chatter): {where}"
    obj = strict_json(out[-1])
    assert isinstance(obj, dict), where
    assert obj.get("status") == status, f"status {obj.get('status')!r}, expected {status!r}: {where}"
    return obj


def need(*paths):
    for p in paths:
        if not os.path.exists(p):
            raise Skip(p + " absent")


def work(name):
    d = os.path.join(WORK, name)
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    return d


def write(path, text, mode="w"):
    with open(path, mode) as f:
        f.write(text)
    return path


def read(path, mode="r"):
    with open(path, mode) as f:
        return f.read()


def fifo_feed(path, data):
    """Makes a FIFO at path and writes data into it from a thread (the reader opens it once)."""
    os.mkfifo(path)
    def feed():
        with open(path, "wb") as f:
            f.write(data)
    t = threading.Thread(target=feed, daemon=True)
    t.start()
    return t


# ---------------------------------------------------------------- rayslam-pgo

@case
def pgo_defaults_converge():
    need(GARAGE)
    obj = run([PGO, GARAGE], 0, "ok")
    assert obj["final_chi2"] < 1.3, obj  # the optimum (1.2387), not a stalled first step
    # The automatic start: Gauss-Newton from chordal stalls on the garage, dog-leg goes on from there.
    assert obj["init"] == "auto" and obj["start"] == "chordal" and obj["runs"] == 2, obj


@case
def pgo_gn_from_chordal_says_stalled():
    need(GARAGE)
    obj = run([PGO, GARAGE, "--method", "gn", "--init", "chordal"], 2, "stalled")
    assert obj["iterations"] == 0, obj


@case
def pgo_rejects_loose_numbers():
    need(TINY)
    for bad in (["--max-iters", "-1"], ["--max-iters", "1e12"], ["--max-iters", "1.9"], ["--robust", "huber:1abc"],
                ["--robust", "huber:-1"], ["--robust", "huber:0"], ["--robust", "huber:nan"], ["--method", "newton"],
                ["--init", "odometry"], ["--max-iter", "3"], ["--out"]):
        obj = run([PGO, TINY] + bad, 1, "error")
        assert bad[0] in obj["error"], obj  # the message names the option


@case
def pgo_out_full_device():
    need(TINY)
    if not os.path.exists("/dev/full"):
        raise Skip("/dev/full absent")
    obj = run([PGO, TINY, "--out", "/dev/full"], 1, "error")
    assert "/dev/full" in obj["error"], obj


@case
def pgo_out_file_size_limit_keeps_old_file():
    need(GARAGE)
    d = work("pgo_fsize")
    out = write(os.path.join(d, "out.g2o"), "old contents\n")
    # SIGXFSZ ignored: the write fails with EFBIG, the program says so.
    run(f"trap '' XFSZ; ulimit -f 64; exec {PGO} {GARAGE} --out {out}", 1, "error", shell=True)
    assert read(out) == "old contents\n"
    # SIGXFSZ default: the process dies mid-write; the old file is intact.
    p = subprocess.run(f"ulimit -f 64; exec {PGO} {GARAGE} --out {out}", shell=True, executable="/bin/bash",
                       capture_output=True)
    assert p.returncode != 0
    assert read(out) == "old contents\n"


@case
def pgo_huge_quaternion_round_trips():
    need(TINY)
    d = work("pgo_quat")
    lines = read(TINY).splitlines()
    for k, l in enumerate(lines):
        if l.startswith("VERTEX_SE3:QUAT"):
            f = l.split()
            lines[k] = " ".join(f[:5] + [str(float(x) * 1e200) for x in f[5:9]])
            break
    src = write(os.path.join(d, "big.g2o"), "\ufeff" + "\n".join(lines) + "\r\n")  # a BOM and CR-LF too
    out = os.path.join(d, "out.g2o")
    run([PGO, src, "--out", out], 0, "ok")
    run([PGO, out], 0, "ok")  # what it wrote reads back


@case
def pgo_reads_a_fifo():
    need(TINY)
    d = work("pgo_fifo")
    path = os.path.join(d, "graph.g2o")
    t = fifo_feed(path, read(TINY, "rb"))
    run([PGO, path], 0, "ok")
    t.join(5)


@case
def pgo_disconnected_graph_named():
    d = work("pgo_disc")
    g = write(os.path.join(d, "disc.g2o"), ISLAND_GRAPH)
    obj = run([PGO, g, "--init", "chordal"], 1, "error")
    assert "not connected" in obj["error"], obj


@case
def pgo_singular_graph_is_a_status_with_one_stdout_line():
    d = work("pgo_singular")
    # Vertex 2 is ungauged (no edge): H is singular for every linear solver; nothing but the JSON reaches stdout.
    g = write(os.path.join(d, "sing.g2o"), ISLAND_GRAPH)
    for solver in ("cholmod", "cholmod-simplicial", "eigen", "dense"):
        for method in ("gn", "lm", "auto"):
            p = subprocess.run([PGO, g, "--solver", solver, "--method", method], capture_output=True, timeout=60)
            out = p.stdout.decode().strip().splitlines()
            if p.returncode == 1 and "CHOLMOD" in p.stderr.decode():
                continue  # a build without CHOLMOD refuses the option
            assert len(out) == 1, (solver, method, out)
            obj = strict_json(out[0])
            assert p.returncode == (0 if obj["status"] == "ok" else 2), (solver, method, obj)
            assert obj["status"] in ("singular", "max_iterations", "ok"), (solver, method, obj)


# ---------------------------------------------------------------- rayslam-ate

@case
def ate_matches_evo():
    need(GT, EST)
    obj = run([ATE, GT, EST, "--align", "se3"], 0, "ok")
    assert abs(obj["rmse"] - 0.013473) < 1e-5, obj


@case
def ate_reads_stdin_and_fifo_once():
    need(GT, EST)
    ref = run([ATE, GT, EST], 0, "ok")
    piped = run([ATE, GT, "-"], 0, "ok", stdin=read(EST, "rb"))
    d = work("ate_fifo")
    path = os.path.join(d, "est.txt")
    t = fifo_feed(path, read(EST, "rb"))
    fifo = run([ATE, GT, path], 0, "ok")
    t.join(5)
    for obj in (piped, fifo):
        assert obj["pairs"] == ref["pairs"] and obj["rmse"] == ref["rmse"], (obj, ref)


@case
def ate_stationary_ground_truth():
    d = work("ate_still")
    gt = write(os.path.join(d, "gt.txt"), "".join(f"{i} 1 2 3 0 0 0 1\n" for i in range(10)))
    est = write(os.path.join(d, "est.txt"), "".join(f"{i} {0.1 * i} 0 0 0 0 0 1\n" for i in range(10)))
    obj = run([ATE, gt, est], 1, "error")
    assert "stationary" in obj["error"], obj
    obj = run([ATE, gt, est, "--align", "se3"], 0, "ok")
    assert obj["rmse"] > 0.1, obj


@case
def ate_no_rpe_pairs_is_not_perfect():
    need(GT, EST)
    obj = run([ATE, GT, EST, "--rpe-delta", "100000"], 2, "no_rpe_pairs")
    assert obj["rpe_trans_rmse"] is None and obj["rpe_pairs"] == 0, obj


@case
def ate_refuses_ambiguous_format():
    d = work("ate_ns")
    text = "".join(f"{1403636580000000000 + i * 50000000} {0.1 * i} {0.01 * i * i} 0 0 0 0 1\n" for i in range(20))
    f = write(os.path.join(d, "ns.txt"), text)
    obj = run([ATE, f, f], 1, "error")
    assert "--format" in obj["error"], obj
    obj = run([ATE, f, f, "--format", "tum", "--est-format", "tum"], 0, "ok")
    assert obj["rmse"] < 1e-9, obj


@case
def ate_rejects_loose_numbers():
    need(GT, EST)
    for bad in (["--max-dt", "nan"], ["--max-dt", "1e400"], ["--max-dt", "-1"], ["--rpe-delta", "1.9"],
                ["--rpe-delta", "0"], ["--align", "sim4"], ["--strict=1"]):
        run([ATE, GT, EST] + bad, 1, "error")
    run([ATE, GT], 1, "error")
    run([ATE, "/nonexistent.txt", EST], 1, "error")


# ---------------------------------------------------------------- rayslam-demo

@case
def demo_creates_out_and_writes_valid_files():
    d = work("demo_out")
    out = os.path.join(d, "a", "b")
    obj = run([DEMO] + DEMO_SMALL + ["--out", out], 0, "ok")
    report = strict_json(read(os.path.join(out, "report.json")))
    assert report["frames"] == obj["frames"] == 8, (report, obj)
    for f in ("frames.tum", "keyframes.tum", "map.ply", "trajectory.svg"):
        assert os.path.getsize(os.path.join(out, f)) > 0, f
    assert not [f for f in os.listdir(out) if ".tmp-" in f or f.startswith(".rayslam")], os.listdir(out)


@case
def demo_trajectory_typo_is_an_error():
    obj = run([DEMO, "--trajectory", "/nonexistent/fr1_xzy.txt"] + DEMO_SMALL, 1, "error")
    assert "fr1_xzy" in obj["error"], obj


@case
def demo_rejects_overflowing_sizes_and_loose_numbers():
    for bad in (["--width", "65536", "--height", "65536"], ["--frames", "1e12"], ["--frames", "1.9"],
                ["--seed", "-1"], ["--frames", "2000000", "--stride", "1000"], ["--stride", "0"],
                ["--noise", "loud"], ["--frames"]):
        run([DEMO] + bad, 1, "error")


@case
def demo_out_unwritable_fails_before_the_run():
    d = work("demo_unwritable")
    run([DEMO] + DEMO_SMALL + ["--out", "/dev/full"], 1, "error")
    blocker = write(os.path.join(d, "file"), "x")
    run([DEMO] + DEMO_SMALL + ["--out", os.path.join(blocker, "sub")], 1, "error")


@case
def demo_file_size_limit_keeps_old_outputs():
    d = work("demo_fsize")
    out = os.path.join(d, "out")
    os.makedirs(out)
    old = write(os.path.join(out, "map.ply"), "old map\n")
    args = " ".join(DEMO_SMALL)
    run(f"trap '' XFSZ; ulimit -f 8; exec {DEMO} {args} --out {out}", 1, "error", shell=True)
    assert read(old) == "old map\n"


@case
def demo_lost_run_reports_null_errors():
    d = work("demo_lost")
    # Three close poses, then jumps of 30 m and a half turn per frame: tracking is lost at once, never regained.
    lines = ["0.0 0 0 0 0 0 0 1"]
    for i in range(1, 12):
        lines.append(f"{0.1 * i} {30.0 * i} {-20.0 * (i % 2)} {15.0 * i} 0 1 0 {0.0 if i % 2 else 1.0}")
    traj = write(os.path.join(d, "jumps.txt"), "\n".join(lines) + "\n")
    out = os.path.join(d, "out")
    obj = run([DEMO, "--trajectory", traj, "--stride", "1", "--frames", "12", "--width", "64", "--height", "48",
               "--out", out], 2, "lost")
    assert obj["lost_frames"] > 0 and obj["ate_all_m"] is None, obj
    report = strict_json(read(os.path.join(out, "report.json")))
    assert report["status"] == "lost" and report["ate_all_m"] is None, report


@case
def demo_reads_a_bom_trajectory():
    need(GT)
    d = work("demo_bom")
    traj = write(os.path.join(d, "gt.txt"), "\ufeff" + read(GT))
    run([DEMO, "--trajectory", traj] + DEMO_SMALL, 0, "ok")


if __name__ == "__main__":
    if sys.argv[4] == "--list":
        print("\n".join(CASES))
        sys.exit(0)
    name = sys.argv[5]
    try:
        CASES[name]()
    except Skip as s:
        print(f"skipped: {s}")
        sys.exit(0)
    print(f"{name}: passed")
