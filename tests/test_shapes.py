"""Analytic shapes: numpy reference vs closed-form surface points, brute force, finite
differences, and the Taichi twin.  Surfaces are sampled here from their own textbook
parametrisations, independently of taichi_tube.geometry.shapes."""
import numpy as np
import pytest
import taichi as ti

from taichi_tube.geometry import shapes as S


def rotation(axis, angle):
    """Rodrigues' formula."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def nearest_distance(samples, x, chunk=20):
    """Brute-force distance from each x to the nearest sample."""
    s2 = np.sum(samples * samples, axis=1)
    out = []
    for xs in np.array_split(x, max(1, len(x) // chunk)):
        d2 = s2[None, :] - 2 * xs @ samples.T + np.sum(xs * xs, axis=1)[:, None]
        out.append(np.sqrt(np.maximum(d2.min(axis=1), 0.0)))
    return np.concatenate(out)


ROT = rotation([1.0, -2.0, 0.5], 0.9)


def make(name, container=False):
    return {
        "plane": lambda: S.Plane([0.1, -0.2, 0.3], [1.0, 2.0, 2.0], container=container),
        "sphere": lambda: S.Sphere([0.1, 0.2, -0.1], 0.4, container=container),
        "cylinder": lambda: S.Cylinder([0.1, 0.0, 0.05], [1.0, 1.0, 0.0], 0.3, container=container),
        "torus": lambda: S.Torus([0.0, 0.1, 0.0], [0.0, 1.0, 1.0], 0.5, 0.2, container=container),
        "capsule": lambda: S.Capsule([-0.3, 0.0, 0.1], [0.3, 0.2, 0.0], 0.25, container=container),
        "box": lambda: S.Box([0.05, 0.0, 0.0], [0.4, 0.3, 0.2], rotation=ROT, container=container),
    }[name]()


NAMES = ["plane", "sphere", "cylinder", "torus", "capsule", "box"]


def frame(axis):
    """Two unit vectors completing the unit ``axis`` to a right-handed frame."""
    t1 = np.cross(axis, [0.3, 0.5, 0.7])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(axis, t1)


def surface(name, shape, rng, n, interior=False):
    """Random obstacle surface points s with outward normal m and analytic H, K there.
    ``interior`` keeps away from box edges and capsule cylinder/cap junctions.
    Also returns the offset range (dmin, dmax) along m over which s stays the closest point."""
    u1, u2 = rng.random(n), rng.random(n)
    if name == "plane":
        t1, t2 = frame(shape.normal)
        s = shape.point + 4.0 * (u1 - 0.5)[:, None] * t1 + 4.0 * (u2 - 0.5)[:, None] * t2
        return s, np.tile(shape.normal, (n, 1)), np.zeros(n), np.zeros(n), (-0.5, 0.5)
    if name == "sphere":
        m = rng.normal(size=(n, 3))
        m /= np.linalg.norm(m, axis=1)[:, None]
        r = shape.radius
        return shape.center + r * m, m, np.full(n, 1 / r), np.full(n, 1 / r ** 2), (-0.5 * r, 0.5)
    if name == "cylinder":
        t1, t2 = frame(shape.axis)
        ph, z = 2 * np.pi * u1, 6.0 * (u2 - 0.5)
        m = np.cos(ph)[:, None] * t1 + np.sin(ph)[:, None] * t2
        r = shape.radius
        s = shape.center + z[:, None] * shape.axis + r * m
        return s, m, np.full(n, 0.5 / r), np.zeros(n), (-0.5 * r, 0.5)
    if name == "torus":
        t1, t2 = frame(shape.axis)
        big, r = shape.major_radius, shape.minor_radius
        ph, th = 2 * np.pi * u1, 2 * np.pi * u2
        rho = np.cos(ph)[:, None] * t1 + np.sin(ph)[:, None] * t2
        m = np.cos(th)[:, None] * rho + np.sin(th)[:, None] * shape.axis
        s = shape.center + big * rho + r * m
        k2 = np.cos(th) / (big + r * np.cos(th))          # textbook torus principal curvature
        return s, m, 0.5 * (1 / r + k2), k2 / r, (-0.5 * r, 0.5 * (big - r))
    if name == "capsule":
        ab = shape.b - shape.a
        length = np.linalg.norm(ab)
        axis = ab / length
        r = shape.radius
        t1, t2 = frame(axis)
        on_cyl = u1 < 0.5
        lo = 0.02 if interior else 0.0
        t = lo + (1 - 2 * lo) * u2
        ph = 2 * np.pi * rng.random(n)
        m_cyl = np.cos(ph)[:, None] * t1 + np.sin(ph)[:, None] * t2
        m_cap = rng.normal(size=(n, 3))
        m_cap /= np.linalg.norm(m_cap, axis=1)[:, None]
        along = m_cap @ axis
        at_b = along > 0
        keep = ~interior | (np.abs(along) > 0.05)
        m_cap[~keep] = axis                               # interior: move near-junction cap points to the pole
        at_b[~keep] = True
        m = np.where(on_cyl[:, None], m_cyl, m_cap)
        base = np.where(on_cyl[:, None], shape.a + t[:, None] * ab,
                        np.where(at_b[:, None], shape.b, shape.a))
        return (base + r * m, m, np.where(on_cyl, 0.5 / r, 1 / r), np.where(on_cyl, 0.0, 1 / r ** 2),
                (-0.5 * r, 0.5))
    if name == "box":
        h = shape.half_extents
        axis = rng.integers(0, 3, n)
        sign = np.where(u1 < 0.5, -1.0, 1.0)
        frac = 0.7 if interior else 1.0
        local = frac * h * (2 * rng.random((n, 3)) - 1)
        local[np.arange(n), axis] = sign * h[axis]
        m_local = np.zeros((n, 3))
        m_local[np.arange(n), axis] = sign
        return (shape.center + local @ shape.rotation.T, m_local @ shape.rotation.T, np.zeros(n),
                np.zeros(n), (-0.25 * h.min(), 0.5))
    raise KeyError(name)


def inside(name, shape, x):
    """Independent membership test of the obstacle solid."""
    if name == "plane":
        return (x - shape.point) @ shape.normal < 0
    if name == "sphere":
        return np.linalg.norm(x - shape.center, axis=1) < shape.radius
    if name == "cylinder":
        rel = x - shape.center
        return np.linalg.norm(np.cross(rel, shape.axis), axis=1) < shape.radius
    if name == "torus":                                      # quartic implicit equation
        rel = x - shape.center
        z = rel @ shape.axis
        q = np.sum(rel * rel, axis=1)
        big, r = shape.major_radius, shape.minor_radius
        return (q + big ** 2 - r ** 2) ** 2 < 4 * big ** 2 * (q - z ** 2)
    if name == "capsule":
        seg = shape.a + np.linspace(0, 1, 4001)[:, None] * (shape.b - shape.a)
        return nearest_distance(seg, x) < shape.radius
    if name == "box":
        return np.all(np.abs((x - shape.center) @ shape.rotation) < shape.half_extents, axis=1)
    raise KeyError(name)


def closed_form_points(name, container, n=200, seed=1):
    """Query points x = s + d m with the expected (container-aware) query there."""
    rng = np.random.default_rng(seed)
    shape = make(name, container)
    s, m, H, K, (dmin, dmax) = surface(name, shape, rng, n, interior=True)
    d = dmin + (dmax - dmin) * rng.random(n)
    sign = -1.0 if container else 1.0
    return shape, s + d[:, None] * m, dict(phi=sign * d, normal=sign * m, closest=s, H=sign * H, K=K)


@pytest.mark.parametrize("container", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_closed_form_points(name, container):
    shape, x, expected = closed_form_points(name, container)
    q = shape.query(x)
    for key, value in expected.items():
        np.testing.assert_allclose(getattr(q, key), value, atol=1e-12, err_msg=key)
    np.testing.assert_allclose(shape.phi(x), expected["phi"], atol=1e-12)


@pytest.mark.parametrize("container", [False, True])
def test_torus_equator_curvatures(container):
    """The brief's values: outer equator kappa = 1/r, 1/(R+r); inner 1/r, -1/(R-r)."""
    shape = make("torus", container)
    big, r = shape.major_radius, shape.minor_radius
    t1, _ = frame(shape.axis)
    sign = -1.0 if container else 1.0
    x = shape.center + np.array([[big + r + 0.05], [big - r - 0.05]]) * t1
    q = shape.query(x)
    np.testing.assert_allclose(q.H, sign * 0.5 * np.array([1 / r + 1 / (big + r), 1 / r - 1 / (big - r)]))
    np.testing.assert_allclose(q.K, [1 / (r * (big + r)), -1 / (r * (big - r))])


@pytest.mark.parametrize("name", NAMES)
def test_phi_vs_brute_force(name):
    """|phi| <= distance to any surface sample (exact), >= nearest sample distance - tol,
    sign from an independent membership test; closest = x - phi n lies on the surface."""
    rng = np.random.default_rng(2)
    shape = make(name)
    samples = surface(name, shape, rng, 300_000)[0]
    x = rng.uniform(-0.9, 0.9, size=(400, 3))
    brute = nearest_distance(samples, x)
    q = shape.query(x)
    assert np.all(np.abs(q.phi) <= brute + 1e-12)
    assert np.max(brute - np.abs(q.phi)) < 0.01
    np.testing.assert_array_equal(q.phi < 0, inside(name, shape, x))
    np.testing.assert_allclose(q.closest, x - q.phi[:, None] * q.normal, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q.normal, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(shape.phi(q.closest), 0.0, atol=1e-12)


def fd_gradient(f, x, eps=1e-6):
    return np.stack([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(3)], axis=1)


def fd_hessian(f, x, eps=1e-4):
    hess = np.empty((len(x), 3, 3))
    e = eps * np.eye(3)
    for i in range(3):
        for j in range(3):
            hess[:, i, j] = (f(x + e[i] + e[j]) - f(x + e[i] - e[j]) - f(x - e[i] + e[j])
                             + f(x - e[i] - e[j])) / (4 * eps * eps)
    return hess


@pytest.mark.parametrize("name", NAMES)
def test_normal_is_fd_gradient(name):
    shape, x, _ = closed_form_points(name, False)
    if name == "box":                     # the box SDF is C1 outside: add edge/corner regions
        rng = np.random.default_rng(3)
        y = rng.uniform(-0.9, 0.9, size=(400, 3))
        x = np.concatenate([x, y[shape.phi(y) > 0.05]])
    np.testing.assert_allclose(shape.query(x).normal, fd_gradient(shape.phi, x), atol=1e-7)


@pytest.mark.parametrize("container", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_curvature_is_fd_hessian_at_closest_point(name, container):
    """|grad Phi| = 1 gives Hess n = 0; at the surface the tangential eigenvalues of Hess Phi
    are +kappa_i in this convention (sphere: Phi = |x-c| - R, Hess = (I - nn)/R, H = +1/R).
    So H = tr(Hess)/2, K = (tr^2 - tr(Hess^2))/2 at x*, to compare with query(x) off-surface."""
    shape, x, _ = closed_form_points(name, container, n=60)
    q = shape.query(x)
    hess = fd_hessian(shape.phi, q.closest)
    tr = np.trace(hess, axis1=1, axis2=2)
    np.testing.assert_allclose(q.H, 0.5 * tr, atol=1e-5)
    np.testing.assert_allclose(q.K, 0.5 * (tr ** 2 - np.einsum("nij,nji->n", hess, hess)), atol=1e-4)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", hess, q.normal), 0.0, atol=1e-5)


@pytest.mark.parametrize("name", NAMES)
def test_container_is_flipped_obstacle(name):
    x = np.random.default_rng(4).uniform(-0.9, 0.9, size=(100, 3))
    obstacle, container = make(name).query(x), make(name, True).query(x)
    for key, sign in dict(phi=-1, normal=-1, H=-1, K=1, closest=1).items():
        np.testing.assert_array_equal(getattr(container, key), sign * getattr(obstacle, key))
    np.testing.assert_array_equal(container.sharp, obstacle.sharp)
    p_obs, p_con = make(name).pack(), make(name, True).pack()
    assert p_obs.shape == (S.PARAM_SIZE,) and p_obs.dtype == np.float64
    assert (p_obs[0], p_con[0]) == (0.0, 1.0)
    np.testing.assert_array_equal(p_obs[1:], p_con[1:])


def test_box_sharp_flags():
    box = make("box")
    rot, h, c = box.rotation, box.half_extents, box.center
    d = 0.07
    corner = np.array([1.0, -1.0, 1.0])
    edge = np.array([1.0, 1.0, 0.3])                          # on the +x,+y edge
    face = np.array([0.5, -0.2, 1.0])                         # on the +z face
    local = np.array([corner * h + d * corner / np.sqrt(3), edge * h + d * np.array([1, 1, 0]) / np.sqrt(2),
                      face * h + d * np.array([0, 0, 1.0]), [0.0, 0.0, 0.0]])
    q = box.query(c + local @ rot.T)
    np.testing.assert_array_equal(q.sharp, [True, True, False, False])
    np.testing.assert_allclose(q.phi[:3], d, atol=1e-12)
    np.testing.assert_allclose(q.closest[:2], c + np.array([corner * h, edge * h]) @ rot.T, atol=1e-12)
    np.testing.assert_array_equal(q.H, 0.0)
    # container: inside points within sharp_band of two adjacent faces (a concave edge/corner)
    band = 0.05
    tank = S.Box(c, h, rotation=rot, container=True, sharp_band=band)
    inner = np.array([[h[0] - 0.02, h[1] - 0.04, 0.0],       # near the +x,+y edge
                      [h[0] - 0.02, h[1] - 0.08, 0.0],       # near the +x face only
                      [-(h[0] - 0.01), h[1] - 0.03, -(h[2] - 0.04)],  # near a corner
                      [0.0, 0.0, 0.0]])
    qt = tank.query(c + inner @ rot.T)
    np.testing.assert_array_equal(qt.sharp, [True, False, True, False])
    np.testing.assert_allclose(qt.phi, [0.02, 0.02, 0.01, h.min()], atol=1e-12)
    np.testing.assert_array_equal(S.Box(c, h, rotation=rot, container=True).query(c + inner @ rot.T).sharp,
                                  [False] * 4)


@pytest.mark.parametrize("bad, param", [
    (lambda: S.Sphere([0, 0, 0], 0.0), "radius"),
    (lambda: S.Plane([0, 0, 0], [0, 0, 0]), "normal"),
    (lambda: S.Cylinder([0, 0, 0], [0, 0, 0], 1.0), "axis"),
    (lambda: S.Cylinder([0, 0, 0], [0, 0, 1], -1.0), "radius"),
    (lambda: S.Torus([0, 0, 0], [0, 0, 1], 0.5, 0.5), "minor_radius"),
    (lambda: S.Torus([0, 0, 0], [0, 0, 0], 0.5, 0.2), "axis"),
    (lambda: S.Capsule([0, 0, 0], [1, 0, 0], 0.0), "radius"),
    (lambda: S.Capsule([0, 0, 0], [0, 0, 0], 0.1), "b"),
    (lambda: S.Box([0, 0, 0], [1, 0, 1]), "half_extents"),
    (lambda: S.Box([0, 0, 0], [1, 1, 1], rotation=2 * np.eye(3)), "rotation"),
    (lambda: S.Box([0, 0, 0], [1, 1, 1], sharp_band=-1.0), "sharp_band"),
])
def test_invalid_parameters(bad, param):
    with pytest.raises(ValueError, match=param):
        bad()


@pytest.mark.parametrize("container", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_surface_mesh(name, container):
    """Vertices on the surface, face normals pointing into the fluid."""
    shape = make(name, container)
    verts, faces = shape.surface_mesh(extent=2.0)
    assert len(faces) >= 200 or name == "box"
    on_surface = np.ones(len(verts), dtype=bool)
    if name == "cylinder":                                   # cap centres lie on the axis
        on_surface = np.abs(np.linalg.norm(np.cross(verts - shape.center, shape.axis), axis=1)
                            - shape.radius) < 1e-9
        assert np.ptp(verts @ shape.axis) == pytest.approx(2.0)
    np.testing.assert_allclose(shape.phi(verts[on_surface]), 0.0, atol=1e-9)
    tri = verts[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.linalg.norm(fn, axis=1)[:, None]
    dots = np.sum(fn * shape.query(tri.mean(axis=1)).normal, axis=1)
    side = np.abs(dots) > 0.5 if name == "cylinder" else np.ones(len(faces), dtype=bool)
    assert np.all(dots[side] > 0.9)


# ----------------------------------------------------------------------------- Taichi twin

TI_SHAPES = [make(n, c) for n in NAMES for c in (False, True)] + [
    S.Box([0.05, 0.0, 0.0], [0.4, 0.3, 0.2], rotation=ROT, container=True, sharp_band=0.1)]


@pytest.fixture(scope="module")
def taichi_results():
    ns, npts = len(TI_SHAPES), 400
    x = np.random.default_rng(5).uniform(-0.9, 0.9, size=(npts, 3))
    kinds = ti.field(ti.i32, shape=ns)
    params = ti.Vector.field(S.PARAM_SIZE, float, shape=ns)
    pts = ti.Vector.field(3, float, shape=npts)
    phi, phi_only, H, K = (ti.field(float, shape=(ns, npts)) for _ in range(4))
    normal, closest = (ti.Vector.field(3, float, shape=(ns, npts)) for _ in range(2))
    sharp = ti.field(ti.i32, shape=(ns, npts))

    @ti.kernel
    def run():
        for s, i in phi:
            p = params[s]
            phi[s, i], normal[s, i], closest[s, i], H[s, i], K[s, i], sharp[s, i] = \
                S.shape_query(kinds[s], p, pts[i])
            phi_only[s, i] = S.shape_phi(kinds[s], p, pts[i])

    kinds.from_numpy(np.array([s.kind for s in TI_SHAPES], dtype=np.int32))
    params.from_numpy(np.stack([s.pack() for s in TI_SHAPES]))
    pts.from_numpy(x)
    run()
    return x, {k: f.to_numpy() for k, f in dict(phi=phi, phi_only=phi_only, normal=normal,
                                                   closest=closest, H=H, K=K, sharp=sharp).items()}


@pytest.mark.parametrize("index", range(len(TI_SHAPES)))
def test_taichi_matches_numpy(taichi_results, index):
    x, got = taichi_results
    ref = TI_SHAPES[index].query(x)
    for key in ("phi", "normal", "closest", "H", "K"):
        np.testing.assert_allclose(got[key][index], getattr(ref, key), atol=1e-10, err_msg=key)
    np.testing.assert_allclose(got["phi_only"][index], ref.phi, atol=1e-10)
    np.testing.assert_array_equal(got["sharp"][index].astype(bool), ref.sharp)
