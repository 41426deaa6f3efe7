"""The Pareto front of (run time, error) points: what tools/pareto.py and a sweep's summary.png mark."""
import numpy as np


def pareto_front(times, errors):
    """Mask of the non-dominated points of (time, error), both smaller-is-better: a point is dominated
    when another is no worse in both and better in one. Equal points do not dominate each other (all
    stay on the front); NaN points are never on it and dominate nothing."""
    t, e = np.asarray(times, dtype=np.float64), np.asarray(errors, dtype=np.float64)
    valid = np.isfinite(t) & np.isfinite(e)
    no_worse = (t[None, :] <= t[:, None]) & (e[None, :] <= e[:, None]) & valid[None, :]
    better = (t[None, :] < t[:, None]) | (e[None, :] < e[:, None])
    return valid & ~np.any(no_worse & better, axis=1)
