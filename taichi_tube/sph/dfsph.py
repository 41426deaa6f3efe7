"""Divergence-free SPH (Bender & Koschier 2015, 2017), SPlisHSPlasH's default pressure solver.

Densities are normalised by rho0 (rho_hat = rho / rho0) and particle volumes are V = m / rho0,
as in SPlisHSPlasH. The boundary enters the way SPlisHSPlasH's implicit (density-map) path does:
    rho_hat_i  = V (W(0) + sum_j W_ij) + rho_B_i                        (rho_B dimensionless)
    d rho_hat_i / d x_i = sum_j V grad W_ij + grad rho_B_i
    D rho_hat_i / Dt    = sum_j V (v_i - v_j) . grad W_ij + (v_i - v_b) . grad rho_B_i
    a_i = - sum_j V (kappa_i + kappa_j) grad W_ij - kappa_i grad rho_B_i
The boundary is not a movable particle, so it adds no |grad|^2 term of its own to the DFSPH
factor. Each application adds m_i kappa_i to ``boundary.pressure_weight[i]``: the force particle i
exerts on the boundary over the step is pressure_weight_i grad rho_B_i (solids/coupling.py).

Each solver is warm-started with half of the last step's total stiffness (Bender & Koschier 2017),
then iterates. The stored values are the ones that do not change with the step size, so an adaptive
step can shrink without the warm start overshooting (the solvers only ever add stiffness, so an
overshoot is never taken back):
  density      kappa_i itself, the pressure p_i = kappa_i rho_i^2 / rho0: at rest it balances gravity
               whatever dt is (kappa dt^2, SPlisHSPlasH's stored value, scales a hydrostatic pressure
               by (dt_old / dt_new)^2 after a step-size change: 8x when dt falls 4x);
  divergence   kappa_v,i dt, a velocity change (SPlisHSPlasH's stored value).
As in SPlisHSPlasH only particles whose prediction from the current velocities needs the solver
(compressed, or compressing) keep their warm start; the others start from zero, so a particle
moving apart is not pushed by last step's pressure.
"""
import taichi as ti

from taichi_tube import runtime
from taichi_tube.sph.kernel import cubic_grad_w_over_r, cubic_w

MIN_NEIGHBORS_DIVERGENCE = 20     # SPlisHSPlasH: no divergence correction for sparse particles (3D)
MIN_ITERATIONS = 2


@ti.data_oriented
class DFSPH:
    """Pressure solver over ``particles`` with neighbour lists from ``grid`` and a boundary."""

    def __init__(self, particles, grid, boundary, solver_config):
        self.p = particles
        self.grid = grid
        self.boundary = boundary
        self.cfg = solver_config
        self.h = 4.0 * particles.particle_radius
        real = runtime.real()
        n = particles.n_max
        self.factor = ti.field(real, n)          # DFSPH alpha_i [m^2]
        self.rho_adv = ti.field(real, n)         # the solver's source: stiffness increment = rho_adv alpha
        self.stiffness = ti.field(real, n)       # kappa_i, summed over the step
        self.stiffness_v = ti.field(real, n)     # kappa_v,i dt, summed over the step
        self.increment = ti.field(real, n)       # this iteration's increment of either
        self.kappa = ti.field(real, n)           # the kappa being applied
        # Per-pair kernel values, computed once per step (list slot k of particle i): every
        # later pass of the step reads them instead of re-evaluating the kernel. The gradient is kept
        # as the scalar s_ij with V grad W_ij = s_ij (x_i - x_j) (positions do not change between the
        # density phase and the solves): a pass streams 4 bytes per pair instead of 12, and the x_j it
        # gathers lie next to the v_j or kappa_j it gathers anyway.
        self.w = ti.field(real, (n, grid.max_neighbors))                   # W_ij
        self.grad_w_scale = ti.field(real, (n, grid.max_neighbors))       # s_ij = V (dW/dr)(r_ij) / r_ij
        # Only the warm-start values outlive a step, so only they follow particle reordering.
        particles.register(self.stiffness, "stiffness")
        particles.register(self.stiffness_v, "stiffness_v")
        self.error_sum = ti.field(real, ())
        self.last_iterations = 0
        self.last_iterations_v = 0

    # ------------------------------------------------------------------ density and factor
    @ti.func
    def _density_task(self, i, k, j, sums: ti.template()):
        """One pass per step: W sum; W_ij and s_ij cached per pair for every later pass."""
        xij = self.p.x[i] - self.p.x[j]
        r = xij.norm()
        w = cubic_w(r, self.h)
        self.w[i, k] = w
        sums[0] += w
        scale = self.p.volume * cubic_grad_w_over_r(r, self.h)
        self.grad_w_scale[i, k] = scale
        g = scale * xij                    # = _grad_w(i, k, j)
        sums[1] += g[0]
        sums[2] += g[1]
        sums[3] += g[2]
        sums[4] += g.dot(g)

    @ti.kernel
    def compute_density_and_factor(self):
        """rho, the DFSPH factor alpha_i = 1 / (|d rho_hat/d x_i|^2 + sum_j |V grad W_ij|^2), and
        the per-pair W_ij and s_ij (valid until the next neighbour build or advection)."""
        for i in range(self.p.n[None]):
            sums = ti.Vector([cubic_w(0.0, self.h), 0.0, 0.0, 0.0, 0.0])
            self.grid.for_all_neighbor_slots(i, self._density_task, sums)
            self.p.rho[i] = self.p.rho0 * (self.p.volume * sums[0] + self.p.rho_b[i])
            grad_i = ti.Vector([sums[1], sums[2], sums[3]]) + self.p.grad_rho_b[i]
            denom = grad_i.dot(grad_i) + sums[4]
            self.factor[i] = 0.0
            if denom > 1.0e-6 / (self.h * self.h):
                self.factor[i] = 1.0 / denom

    # ------------------------------------------------------------------ shared pieces
    @ti.func
    def _grad_w(self, i, k, j):
        """V grad W_ij of list slot k (neighbour j) from the cached s_ij."""
        return self.grad_w_scale[i, k] * (self.p.x[i] - self.p.x[j])

    @ti.func
    def _rate_task(self, i, k, j, rate: ti.template()):
        rate += (self.p.v[i] - self.p.v[j]).dot(self._grad_w(i, k, j))

    @ti.func
    def _density_rate(self, i):
        """D rho_hat_i / Dt from the current velocities, boundary included."""
        rate = 0.0 * self.p.rho[i]
        self.grid.for_all_neighbor_slots(i, self._rate_task, rate)
        return rate + self.p.v[i].dot(self.p.grad_rho_b[i]) - self.boundary.vb_dot_grad[i]

    @ti.func
    def _pressure_task(self, i, k, j, acc: ti.template()):
        acc -= (self.kappa[i] + self.kappa[j]) * self._grad_w(i, k, j)

    @ti.func
    def _accelerate(self, i, dt):
        """v_i += dt a_i with the current kappa; accumulates the boundary's pressure weight."""
        acc = ti.Vector([0.0, 0.0, 0.0]) * self.p.rho[i]
        self.grid.for_all_neighbor_slots(i, self._pressure_task, acc)
        self.boundary.pressure_weight[i] += self.p.mass * self.kappa[i]
        self.p.v[i] += dt * (acc - self.kappa[i] * self.p.grad_rho_b[i])

    @ti.func
    def _set_increment(self, i, scale):
        """This iteration's stiffness increment rho_adv_i alpha_i and the kappa it applies, scale times it
        (written by the predict kernels, so that a correction is one pass over the particles)."""
        self.increment[i] = self.rho_adv[i] * self.factor[i]
        self.kappa[i] = scale * self.increment[i]

    @ti.kernel
    def _correct(self, stiffness: ti.template(), dt: float):
        """Apply the last prediction's kappa; its increment summed into ``stiffness``."""
        for i in range(self.p.n[None]):
            stiffness[i] += self.increment[i]
            self._accelerate(i, dt)

    def _iterate(self, predict, stiffness, scale, dt, tolerance, max_iterations, min_iterations):
        """Warm start, then predict / correct until the average error is within tolerance; the
        applied kappa is scale * stiffness."""
        n = max(self.p.num_active, 1)
        if self.cfg.warm_start:
            predict(dt, scale)
            self._warm_start(stiffness, scale, dt)
        else:
            stiffness.fill(0)
        iterations = 0
        while iterations < max_iterations:
            predict(dt, scale)
            if iterations >= min_iterations and self.error_sum[None] / n <= tolerance:
                break
            self._correct(stiffness, dt)
            iterations += 1
        return iterations

    @ti.kernel
    def _warm_start(self, stiffness: ti.template(), scale: float, dt: float):
        """Half the last step's stiffness where the prediction without it needs the solver, else 0; applied."""
        for i in range(self.p.n[None]):
            stiffness[i] = 0.5 * stiffness[i] if self.rho_adv[i] > 0.0 else 0.0
            self.kappa[i] = scale * stiffness[i]
        for i in range(self.p.n[None]):
            self._accelerate(i, dt)

    # ------------------------------------------------------------------ density solver
    @ti.kernel
    def _predict_density(self, dt: float, scale: float):
        """The predicted compression max(rho_hat*, 1) - 1 (never tension), summed as the error;
        rho_adv = compression / dt^2, so rho_adv alpha is a kappa (the increment, applied as scale times it)."""
        self.error_sum[None] = 0.0
        for i in range(self.p.n[None]):
            predicted = self.p.rho[i] / self.p.rho0 + dt * self._density_rate(i)
            compression = ti.max(predicted, 1.0) - 1.0
            self.rho_adv[i] = compression / (dt * dt)
            self._set_increment(i, scale)
            self.error_sum[None] += compression

    def solve_density(self, dt: float) -> int:
        """Correct velocities so that the predicted density is rho0 (average error <= max_error %)."""
        self.last_iterations = self._iterate(self._predict_density, self.stiffness, 1.0, dt,
                                             self.cfg.max_error * 0.01, self.cfg.max_iterations, MIN_ITERATIONS)
        return self.last_iterations

    def density_error(self) -> float:
        """The density solve's mean predicted compression (rho_hat* - 1, relative to rho0) at its last prediction,
        read after solve_density (sim.step does): below max_error once it converged; before its last correction
        if it ran out of iterations."""
        return self.error_sum[None] / max(self.p.num_active, 1)

    # ------------------------------------------------------------------ divergence solver
    @ti.kernel
    def _predict_divergence(self, dt: float, scale: float):
        """rho_adv = max(D rho_hat / Dt, 0) for particles with enough neighbours (rho_adv alpha is
        a kappa_v dt, the increment, applied as scale times it)."""
        self.error_sum[None] = 0.0
        for i in range(self.p.n[None]):
            rate = 0.0 * self.p.rho[i]
            if self.grid.num_neighbors[i] >= MIN_NEIGHBORS_DIVERGENCE:
                rate = ti.max(self._density_rate(i), 0.0)
            self.rho_adv[i] = rate
            self._set_increment(i, scale)
            self.error_sum[None] += rate

    def solve_divergence(self, dt: float) -> int:
        """Correct velocities so that D rho / Dt = 0 (average error <= max_error_v % per second)."""
        self.last_iterations_v = self._iterate(self._predict_divergence, self.stiffness_v, 1.0 / dt, dt,
                                               self.cfg.max_error_v * 0.01 / dt, self.cfg.max_iterations_v, 1)
        return self.last_iterations_v

    # ------------------------------------------------------------------ output
    @ti.kernel
    def compute_pressure(self):
        """p_i = kappa_i rho_i^2 / rho0 (a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij)."""
        for i in range(self.p.n[None]):
            self.p.pressure[i] = self.stiffness[i] * self.p.rho[i] * self.p.rho[i] / self.p.rho0
