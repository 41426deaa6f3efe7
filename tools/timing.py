"""Shared timing helper for the benchmark tools (run from the repository root)."""
import time

import numpy as np
import taichi as ti


def report_timed(label, fn, repeats, width=28):
    """Call fn once to compile and warm up, then `repeats` times; print median and min in ms."""
    fn()
    samples = []
    for _ in range(repeats):
        ti.sync()
        t0 = time.perf_counter()
        fn()
        ti.sync()
        samples.append((time.perf_counter() - t0) * 1e3)
    print(f"  {label:<{width}s} median {np.median(samples):8.3f} ms   min {min(samples):8.3f} ms")
    return min(samples)
