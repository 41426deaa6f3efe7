"""The Tube Maps closed form against ground truth (accurate integration of Eq. 8), its Taichi twin,
its derivative and its generated tables."""
import numpy as np
import pytest
import taichi as ti

from taichi_tube.boundary import tube
from taichi_tube.reference import ground_truth as gt

H_SUPPORT = 0.1
D_OVER_H = np.linspace(-0.5, 1.0, 31)


def _max_error(order, exact, H, K, h=H_SUPPORT):
    return np.max(np.abs(tube.rho_b(D_OVER_H * h, H, K, h, order=order) - exact))


def test_plane_is_exact():
    d = np.linspace(-1.5, 1.5, 61) * H_SUPPORT
    exact = gt.rho_b_plane(d, H_SUPPORT)
    for order in (0, 1, 2):
        assert np.max(np.abs(tube.rho_b(d, 0.0, 0.0, H_SUPPORT, order=order) - exact)) <= 1e-12


@pytest.mark.parametrize("container", [False, True])
def test_sphere_second_order_accuracy_and_convergence(container):
    errors = {}
    for h_over_r in (0.05, 0.1, 0.2):
        R = H_SUPPORT / h_over_r
        exact = gt.rho_b_sphere(D_OVER_H * H_SUPPORT, R, H_SUPPORT, container=container)
        H, K = gt.foot_curvature_sphere(R, container)
        errors[h_over_r] = {o: _max_error(o, exact, H, K) for o in (0, 1, 2)}
    assert errors[0.1][2] <= 2e-4
    assert errors[0.2][2] <= 1.5e-3
    assert errors[0.1][0] >= 100 * errors[0.1][2]          # at least 100x better than planar
    # Third-order remainder: about 8x smaller per halving of h/R (first order: about 4x).
    for coarse, fine in ((0.2, 0.1), (0.1, 0.05)):
        assert 6.0 < errors[coarse][2] / errors[fine][2] < 10.0
        assert 3.0 < errors[coarse][1] / errors[fine][1] < 5.0


@pytest.mark.parametrize("container", [False, True])
def test_cylinder_second_order_accuracy(container):
    errors = {}
    for h_over_r in (0.1, 0.2):
        R = H_SUPPORT / h_over_r
        exact = gt.rho_b_cylinder(D_OVER_H * H_SUPPORT, R, H_SUPPORT, container=container)
        H, K = gt.foot_curvature_cylinder(R, container)
        errors[h_over_r] = _max_error(2, exact, H, K)
    assert errors[0.1] <= 2e-4
    assert errors[0.2] <= 1.5e-3
    assert 6.0 < errors[0.2] / errors[0.1] < 10.0


@pytest.mark.parametrize("side,container", [("outer", False), ("inner", False), ("outer", True)])
def test_torus_second_order_accuracy(side, container):
    """Torus with major radius 3x the tube radius; the inner side has K < 0."""
    for h_over_r, bound in ((0.1, 2e-4), (0.2, 1.5e-3)):
        r = H_SUPPORT / h_over_r
        exact, _ = gt.rho_b_torus(D_OVER_H * H_SUPPORT, 3 * r, r, H_SUPPORT, side=side, container=container)
        H, K = gt.foot_curvature_torus(3 * r, r, side, container)
        assert _max_error(2, exact, H, K) <= bound


def test_paper_formula_as_printed_is_worse_than_planar():
    """The literal Appendix C (order='paper') errs by ~5e-2 at h/R = 0.1 on a sphere."""
    R = H_SUPPORT / 0.1
    exact = gt.rho_b_sphere(D_OVER_H * H_SUPPORT, R, H_SUPPORT)
    H, K = gt.foot_curvature_sphere(R, False)
    assert _max_error("paper", exact, H, K) > _max_error(0, exact, H, K) > 100 * _max_error(2, exact, H, K)


def test_value_and_derivative_are_continuous_across_knots():
    h, factor = 1.0, 5.0
    knots = np.array([-1.0, -0.5, 0.0, 0.5, 1.0]) + 1.0 / factor
    eps = 1e-9
    for H, K in ((0.0, 0.0), (0.3, 0.09), (-0.2, 0.04), (0.25, -0.05)):
        below = tube.rho_b_and_derivative(knots - eps, H, K, h)
        above = tube.rho_b_and_derivative(knots + eps, H, K, h)
        assert np.max(np.abs(below[0] - above[0])) < 1e-8
        assert np.max(np.abs(below[1] - above[1])) < 1e-6


def test_derivative_matches_finite_differences(rng):
    d = rng.uniform(-0.6, 1.3, 500) * H_SUPPORT
    H, K = rng.uniform(-4, 4, 500), rng.uniform(-4, 16, 500)
    step = 1e-7 * H_SUPPORT
    _, slope = tube.rho_b_and_derivative(d, H, K, H_SUPPORT)
    fd = (tube.rho_b(d + step, H, K, H_SUPPORT) - tube.rho_b(d - step, H, K, H_SUPPORT)) / (2 * step)
    assert np.max(np.abs(fd - slope)) <= 1e-6 * np.max(np.abs(slope))


def test_other_gamma_factor_matches_ground_truth():
    d = D_OVER_H * H_SUPPORT
    exact = gt.rho_b_plane(d, H_SUPPORT, factor=2.5)
    assert np.max(np.abs(tube.rho_b(d, 0.0, 0.0, H_SUPPORT, factor=2.5) - exact)) <= 1e-12


def test_curvature_threshold_falls_back_to_planar():
    d = D_OVER_H * H_SUPPORT
    H, K = 6.0, 20.0                       # kappa = 10 and 2: kappa_max h = 1.0
    planar = tube.rho_b(d, H, K, H_SUPPORT, order=0)
    below, _ = tube.rho_b_and_derivative(d, H, K, H_SUPPORT, curvature_threshold=1.01)
    above, _ = tube.rho_b_and_derivative(d, H, K, H_SUPPORT, curvature_threshold=0.99)
    assert np.max(np.abs(above - planar)) == 0.0
    assert np.max(np.abs(below - planar)) > 1e-3


def test_bad_order_and_factor_are_rejected():
    with pytest.raises(ValueError, match="order"):
        tube.rho_b(0.0, 0.0, 0.0, 1.0, order=3)
    with pytest.raises(ValueError, match="factor"):
        tube.rho_b(0.0, 0.0, 0.0, 1.0, factor=0.0)


@pytest.mark.parametrize("order,threshold", [(2, None), (1, None), ("paper", None), (2, 0.5)])
def test_taichi_matches_numpy(rng, order, threshold):
    n = 4000
    d = rng.uniform(-1.5, 1.5, n) * H_SUPPORT
    H, K = rng.uniform(-6, 6, n), rng.uniform(-10, 36, n)
    fields = [ti.field(ti.f64, n) for _ in range(5)]
    for field, values in zip(fields, (d, H, K)):
        field.from_numpy(values)
    fn = tube.tube_func(order, 5.0, threshold)

    @ti.kernel
    def run(h: ti.f64):
        for i in range(n):
            fields[3][i], fields[4][i] = fn(fields[0][i], fields[1][i], fields[2][i], h)

    run(H_SUPPORT)
    rho, slope = tube.rho_b_and_derivative(d, H, K, H_SUPPORT, order=order, curvature_threshold=threshold)
    assert np.max(np.abs(fields[3].to_numpy() - rho)) <= 1e-12
    assert np.max(np.abs(fields[4].to_numpy() - slope)) <= 1e-12 * np.max(np.abs(slope)) / H_SUPPORT


def test_generated_tables_are_up_to_date():
    pytest.importorskip("sympy")
    import importlib.util
    import pathlib
    path = pathlib.Path(__file__).resolve().parents[1] / "tools" / "derive_tube.py"
    spec = importlib.util.spec_from_file_location("derive_tube", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--check"]) == 0


@pytest.mark.parametrize("shape,container", [("sphere", False), ("sphere", True), ("cylinder", False),
                                             ("cylinder", True)])
def test_wall_offset_is_eq8_for_the_solid_shrunk_by_delta(shape, container):
    """wall_offset w evaluates Eq. 8 for the solid shrunk by delta = w h / factor: against the ground
    truth of that smaller solid (a larger cavity for a container) at d + delta, as accurate as the
    unshifted closed form is against its own solid; and far from what the unshifted form gives."""
    h, R = H_SUPPORT, 0.1 / 0.15
    d = D_OVER_H * h
    exact_of = {"sphere": gt.rho_b_sphere, "cylinder": gt.rho_b_cylinder}[shape]
    curvature = {"sphere": gt.foot_curvature_sphere, "cylinder": gt.foot_curvature_cylinder}[shape]
    H, K = curvature(R, container)
    for w in (0.5, 1.0):
        delta = w * h / 5.0
        R_shifted = R + delta if container else R - delta
        exact = exact_of(d + delta, R_shifted, h, container=container)
        shifted = tube.rho_b(d, H, K, h, wall_offset=w)
        assert np.max(np.abs(shifted - exact)) <= 5e-4
        assert np.max(np.abs(tube.rho_b(d, H, K, h) - exact)) >= 0.05      # the shift is not a no-op
    # the Taichi twin applies the same shift
    fn = tube.tube_func(2, 5.0, None, 1.0)
    out = ti.ndarray(ti.f64, (len(d), 2))

    @ti.kernel
    def run(n: ti.i32, dd: ti.types.ndarray(), o: ti.types.ndarray()):
        for i in range(n):
            o[i, 0], o[i, 1] = fn(dd[i], H, K, h)

    dd = ti.ndarray(ti.f64, len(d))
    dd.from_numpy(d)
    run(len(d), dd, out)
    rho, slope = tube.rho_b_and_derivative(d, H, K, h, wall_offset=1.0)
    np.testing.assert_allclose(out.to_numpy()[:, 0], rho, atol=1e-12)
    np.testing.assert_allclose(out.to_numpy()[:, 1], slope, atol=1e-9)
