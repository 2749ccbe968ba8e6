"""Call overhead of the Python package on small inputs (issue 21's target: ≤ 5 µs per call), beside NumPy's own
call cost on the same arrays. Prints one JSON line: median µs per call over 7 repeats of N calls each.

    PYTHONPATH=build/python python bench/python/bench_calls.py [--calls 20000]
"""
from __future__ import annotations

import argparse
import json
import statistics
import timeit

import numpy as np

import rayslam
from rayslam import _rayslam


def median_us(fn, calls: int) -> float:
    return statistics.median(timeit.repeat(fn, number=calls, repeat=7)) / calls * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=20000)
    n = ap.parse_args().calls
    xi = np.full((1, 7), 0.1)
    T = rayslam.Sim3.exp(xi)
    p = np.ones((1, 3))
    out = {
        "numpy_add_1x8_us": median_us(lambda: np.add(T, T), n),
        "sim3_exp_1_us": median_us(lambda: rayslam.Sim3.exp(xi), n),
        "sim3_exp_1_extension_us": median_us(lambda: _rayslam.sim3_exp(xi), n),
        "sim3_compose_1_us": median_us(lambda: rayslam.Sim3.compose(T, T), n),
        "sim3_act_1_us": median_us(lambda: rayslam.Sim3.act(T, p), n),
        "sim3_log_1000_us": median_us(lambda: rayslam.Sim3.log(np.repeat(T, 1000, 0)), max(1, n // 100)),
    }
    print(json.dumps({k: round(v, 3) for k, v in out.items()}))


if __name__ == "__main__":
    main()
