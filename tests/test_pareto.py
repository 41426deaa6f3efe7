"""tools/pareto.py: the Pareto front of (time, error) points, and the table of knobs it runs.

Expected fronts are worked out by hand from the points' coordinates. Wrong models this was run against:
a strict inequality in both coordinates (ties in one coordinate kept: fails the equal-time and
equal-error cases), `<=` in both (equal points removing each other: fails the duplicate case).
"""
import importlib.util
import pathlib

import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "tools" / "pareto.py"
_SPEC = importlib.util.spec_from_file_location("pareto", _PATH)
pareto = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(pareto)


def test_dominated_points_are_excluded():
    # (time, error): a fast inaccurate, a slow accurate, one in between on the front, two dominated
    points = [(1.0, 1e-1), (100.0, 1e-5), (10.0, 1e-3), (20.0, 1e-2), (200.0, 1e-4)]
    front = pareto.pareto_front(*zip(*points))
    assert front.tolist() == [True, True, True, False, False]


@pytest.mark.parametrize("points,expected", [
    ([(5.0, 1e-3), (5.0, 1e-3)], [True, True]),              # equal points: neither dominates
    ([(5.0, 1e-3), (5.0, 1e-2)], [True, False]),             # same time, worse error
    ([(5.0, 1e-3), (9.0, 1e-3)], [True, False]),             # same error, slower
    ([(5.0, 1e-3), (5.0, 1e-3), (6.0, 1e-3)], [True, True, False]),
])
def test_ties(points, expected):
    assert pareto.pareto_front(*zip(*points)).tolist() == expected


def test_missing_values_are_never_on_the_front_and_dominate_nothing():
    front = pareto.pareto_front([1.0, np.nan, 3.0], [np.nan, 1e-6, 1e-2])
    assert front.tolist() == [False, False, True]


def test_a_method_the_factory_lacks_is_skipped_with_a_line(capsys):
    table = {"tube_maps": [pareto.Knob("tube_maps", "order 2", {"order": 2}),
                           pareto.Knob("tube_maps", "order 2 grid", {"order": 2}, {"boundary_values": "grid"}, True)],
             "no_such_method": [pareto.Knob("no_such_method", "k", {})]}
    knobs = pareto.runnable_knobs(table, ["tube_maps", "no_such_method"], with_mesh=False)
    assert [k.label for k in knobs] == ["order 2"]                # the grid knob needs a mesh
    assert "skipping no_such_method" in capsys.readouterr().out


def test_table_lengths_are_in_units_of_h():
    knob = next(k for k in pareto.knob_table([8], [0.25], [0.5])["density_maps"])
    config = knob.boundary_config(0.2)
    assert config.method == "density_maps" and config.quadrature_nodes == 8
    assert config.map_spacing == pytest.approx(0.05) and config.wall_offset == 0.0
