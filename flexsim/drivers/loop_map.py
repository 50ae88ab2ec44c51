r"""The sampled closed loop linearised (issue 21): the sample-to-sample map of the driver
(``flexsim.drivers.closed_loop_chain``) and its eigenvalues; the closed-loop build that uses them
(``finish_loop``: input shapers designed on the closed loop's own modes, ``shaper.joint:
loop``).

The closed loop is a map from one sample to the next: at t_k the controller reads the sensors
(``measure``), estimates (``estimate``), evaluates its law (``control_torque``, the damping
layer), queues the torque behind its delay, and the plant integrates under the held torque for
h = ``sample_time`` (RK4 at dt, as the run does).  Its state is z = [plant state x (the work row
left out), the torques already queued (delay), the damping layer's state, the previous
modal-rate estimate (``top-row``), the torque held over the last sample].  ``analyse``
linearises that map about the start with the reference held there, z_{k+1} ≈ Φ z_k, by central
differences of the driver's own functions, so what is analysed is the loop that runs, sensing
and hold and delay included (noise and encoder resolution left out).

Accuracy (issue 21).  The exact plant's sensor rates are themselves central differences along
the velocity, ẏ = (y(α + ε α̇) − y(α − ε α̇)) / 2ε with ε = 1e-6 s in a run; nested inside a
difference of step δ that loses round-off/(ε δ) (~1e-4 in |λ| where undamped modes alias into
near-defective clusters).  About a start at rest (α̇₀ = 0) the rate reading is linear in α̇
(y depends on α only), so the analysis takes ε = 1 s there: the rate column of Φ is then the
same central difference of y with step δ as every other column, exact to O(δ²).  Φ is formed
with δ = ``EPS`` and with 2 δ; the difference of their spectral radii is the linearisation's
``resolution`` (measured: 1e-14 to 2e-9 on the exact plant, 1e-15 on the modal one).

The spectral radius ρ = max |λ(Φ)| decides: stable (ρ < 1 − band), marginal (|ρ − 1| ≤ band)
or unstable, band = max(``FLOOR``, 10 × resolution).  ``FLOOR`` = 1e-6: an eigenvalue within
1e-6 of the unit circle decays or grows by e only after 1e6 samples (2000 s at h = 2 ms), which
is no stability in any practical sense, and it is the order of the dissipation that RK4 itself
adds to a mode with ω dt ≈ 0.2 ((ω dt)⁶/144 per step) — an undamped mode of the plant (the
elastic modes that frame feedback leaves alone) is reported marginal, not stable by the
integrator's grace.  Each eigenvalue is a closed-loop mode: s = ln(λ)/h, frequency ω = |s|
[rad/s], damping ratio ζ = −Re s/|s|.

Modes the loop does not reach (issue 21, third pass).  The map is also differentiated with
respect to an additive torque at the controller's output (``du``): B = ∂z_{k+1}/∂T (n, P),
and the output's own derivative C = ∂T/∂z_k (P, n), so Φ = Φ_open + B C with Φ_open the loop
broken at the torque (the plant and the controller's internal states, not driven by the law).
A mode (λ, v, w) of Φ that the law cannot see (C v = 0) or cannot excite (wᴴ B = 0) is a mode of
Φ_open too, with the same eigenvalue (the PBH test); so an eigenvalue within 10 × the
eigenvalues' own finite-difference noise (their move between δ and 2 δ) of one of Φ_open's,
at both steps, is one the feedback leaves where the plant has it (``LoopModes.fixed``).  The
undamped elastic modes that frame feedback cannot see (the pinned-free modes are decoupled from
the frame, ∫ m x φ dx = 0) are such modes: on the exact plant they sit at the plant's own
e^{iω_k h}, |z| = 1 to 1e-9.  The verdict is decided on the modes the loop reaches: stable
when all of them are inside the circle by more than the band, with the unreached ones named
beside it; unstable when any eigenvalue, reached or not, is outside by more than the band.

Along the run.  A linearisation about rest cannot show a divergence that grows with
amplitude (the paper's deadbeat laws on the exact plant: the 785 N m start-up torque bends
the link, the rigid model misses a quarter of the torque, the deadbeat gains feed it back).
``along_run`` runs the noise-free loop from its start with its real references, Jacobian by
Jacobian of this same map (steps ``RUN_EPS`` and 2 ``RUN_EPS``: the exact plant's sensor rates
are then the run's own nested differences, ε = 1e-6 s, resolved to ~1e-6), and reports the
spectral radius of their product over N samples as a growth per sample ρ(Φ_N ⋯ Φ_1)^(1/N):
for a time-invariant loop exactly ρ(Φ) (tested), along a diverging run the finite-time growth
of the worst small error (Fig. 11 on the exact plant: ×1600 in its first 0.05 s, 1.34 per
sample; on the paper's modal plant 0.99995).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from flexsim.errors import ScenarioError
from flexsim.rk4 import RK4, rk_step

# (no import of flexsim.drivers.closed_loop_chain: the loop's own functions come with it, as
# ``cl.driver``, so that this module stays out of the build's import cycle)

EPS = 1e-6
FLOOR = 1e-6


@dataclass(frozen=True)
class LoopModes:
    """The linearised sampled loop: Φ's eigenvalues by decreasing modulus, h [s], n_z, and
    the spectral radius's resolution (module docstring)."""

    eigenvalues: np.ndarray
    h: float
    n_states: int
    resolution: float = 0.0
    shift: np.ndarray | None = None    # each eigenvalue's distance to the broken loop's
    shift_2: np.ndarray | None = None  # (Φ_open) nearest one, with steps δ and 2 δ
    eigenvalues_2: np.ndarray | None = None  # Φ's, with the step 2 δ

    @property
    def band(self) -> float:
        """|ρ − 1| up to which the loop is called marginal (module docstring)."""
        return max(FLOOR, 10.0 * self.resolution)

    @property
    def spectral_radius(self) -> float:
        return float(abs(self.eigenvalues[0]))

    def s(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(self.eigenvalues.astype(complex)) / self.h

    @cached_property
    def eigen_resolution(self) -> float:
        """How far Φ's eigenvalues with |z| >= 1/2 move between the steps δ and 2 δ (the
        largest such move, each eigenvalue to its nearest): the finite-difference noise of an
        eigenvalue, which near-defective clusters of aliased undamped modes amplify.  (The
        eigenvalues near 0 are left out: a deadbeat law's Jordan blocks there move by the
        square root of the noise, and are far from the question of stability.)"""
        if self.eigenvalues_2 is None:
            return 0.0
        lam, lam2 = self.eigenvalues[np.abs(self.eigenvalues) >= 0.5], self.eigenvalues_2
        if not lam.size:
            return 0.0
        return float(np.max(np.min(np.abs(lam[:, None] - lam2[None, :]), axis=1)))

    @cached_property
    def fixed(self) -> np.ndarray:
        """Eigenvalues the feedback does not move: at both steps within 10 ×
        ``eigen_resolution`` of an eigenvalue of the broken loop Φ_open = Φ − B C.  A PBH
        test in one number: a mode the law cannot see (C v = 0) or cannot excite (wᴴ B = 0)
        is a mode of Φ_open too (module docstring)."""
        if self.shift is None:
            return np.zeros(self.eigenvalues.size, bool)
        return ((np.maximum(self.shift, self.shift_2) <= 10.0 * self.eigen_resolution)
                & (np.abs(self.eigenvalues) >= 0.5))

    @property
    def unreached(self) -> np.ndarray:
        """The ``fixed`` eigenvalues near the unit circle (|z| >= 1 − band): the plant's
        undamped modes that the loop leaves undamped."""
        return self.fixed & (np.abs(self.eigenvalues) >= 1.0 - self.band)

    @property
    def reached_radius(self) -> float:
        """max |z| over the modes the feedback moves (``fixed`` left out)."""
        lam = np.abs(self.eigenvalues[~self.fixed])
        return float(lam.max()) if lam.size else 0.0

    @property
    def n_unreached(self) -> int:
        """Modes near the circle that the loop leaves where the plant has them (conjugate
        pairs count once)."""
        lam = self.eigenvalues[self.unreached]
        return int(np.sum(lam.imag >= 0))

    @property
    def verdict(self) -> str:
        """unstable: some |z| > 1 + band (reached by the loop or not); marginal: a mode the
        loop reaches within the band of the circle; stable: every mode the loop reaches
        inside it — the modes it does not reach (``unreached``) are the plant's own, and
        are reported beside the verdict, not hidden in it."""
        rho, band = self.spectral_radius, self.band
        if rho > 1 + band:
            return "unstable"
        return "marginal" if self.reached_radius >= 1 - band else "stable"

    def oscillatory(self) -> tuple[np.ndarray, np.ndarray]:
        """Frequencies ω [rad/s] and damping ratios of the oscillatory modes (one per
        conjugate pair), ascending in ω."""
        s = self.s()
        keep = (self.eigenvalues.imag > 1e-12) & np.isfinite(s.real)
        w = np.abs(s[keep])
        z = -s[keep].real / w
        o = np.argsort(w)
        return w[o], z[o]


@dataclass(frozen=True)
class _Hold:
    """θ_a = ``start`` for all t."""

    start: np.ndarray

    def __call__(self, t):
        z = np.zeros(np.broadcast(np.asarray(t), self.start).shape)
        return self.start + z, z, z

    @property
    def end_time(self) -> np.ndarray:
        return np.zeros(1)


def _quiet(cl, hold: bool = True):
    """The loop without sensor noise and encoder resolution, the reference held at start
    (``hold``) or as it runs."""
    links = tuple(replace(ls, noise=0 * ls.noise, rate_noise=0 * ls.rate_noise)
                  for ls in cl.links)
    refs = (tuple(_Hold(np.asarray(fn(0.0)[0], float).reshape(1)) for fn in cl.references)
            if hold else cl.references)
    return replace(cl, links=links, enc_noise=0 * cl.enc_noise,
                   enc_rate_noise=0 * cl.enc_rate_noise, enc_resolution=0 * cl.enc_resolution,
                   references=refs)


def sample_map(cl, z: np.ndarray, du: np.ndarray | None = None, t: float = 0.0,
               torque_out: list | None = None) -> np.ndarray:
    """z_{k+1} (n_z, B) from z_k (n_z, B) at t_k = ``t`` (module docstring); ``du`` (B, P) is
    added to the controller's output torque (the loop broken there: ``_jacobians``), and the
    output (B, P) is appended to ``torque_out`` when given."""
    x0 = cl.plant_system.x0
    nx = x0.shape[1] - 1
    B = z.shape[1]
    P, d = cl.n_inputs, cl.delay
    vi = cl.modal_index
    nxi = cl.damping.n_state if cl.damping is not None else 0
    x = np.vstack([z[:nx], np.zeros((1, B))])
    o = nx
    pending = [z[o + i * P:o + (i + 1) * P].T.copy() for i in range(d)]
    o += d * P
    xi = z[o:o + nxi].T.copy() if nxi else None
    o += nxi
    nlq = cl.lqg.n_state if cl.lqg is not None else 0
    xl = z[o:o + nlq].T.copy() if nlq else None
    o += nlq
    top = cl.kind == "top-row"
    ud_prev = z[o:o + vi.size].T if top else None
    measure, estimate, control_torque = cl.driver
    rng = np.random.default_rng(0)
    q, q_d, s, s_d = measure(cl, x, rng)
    est = estimate(cl, q, q_d, s, s_d)
    v_dd = np.zeros((B, vi.size))
    ud = None
    if top:
        ud = est.y_d[:, vi]
        v_dd = (ud - ud_prev) / cl.h
    off = None
    if cl.damping is not None:
        off = cl.damping.offset(xi, cl.p)
        add, xi = cl.damping(xi, s, z_applied_torque(cl, z, B))
    if nlq:
        T_c, xl = cl.lqg_step(xl, t, q, s)
    else:
        T_c = control_torque(cl, est, t, pending, v_dd, (q, q_d, s, s_d), off)
    if cl.damping is not None:
        T_c = T_c.copy()
        T_c[:, :add.shape[1]] += add
    if du is not None:
        T_c = T_c + du
    if torque_out is not None:
        torque_out.append(T_c)
    pending.append(T_c)
    T = pending.pop(0)
    f = cl.plant.dynamics(lambda t_, t_mid: T, cl.act)
    for i in range(cl.steps_per_sample):
        x = rk_step(RK4, f, t + i * cl.dt, x, cl.dt)
    parts = [x[:nx]] + [p.T for p in pending]
    if nxi:
        parts.append(xi.T)
    if nlq:
        parts.append(xl.T)
    if top:
        parts.append(ud.T)
    parts.append(T.T)  # the torque now held (the static part of the next PPF reading)
    return np.vstack(parts)


def z_applied_torque(cl, z: np.ndarray, B: int) -> np.ndarray:
    """The torque held over the sample before t_k: the last block of z."""
    P = cl.n_inputs
    return z[-P:].T


def _state_size(cl) -> tuple[int, np.ndarray]:
    nx = cl.plant_system.x0.shape[1] - 1
    n = (nx + cl.delay * cl.n_inputs + (cl.damping.n_state if cl.damping is not None else 0)
         + (cl.lqg.n_state if cl.lqg is not None else 0)
         + (cl.modal_index.size if cl.kind == "top-row" else 0) + cl.n_inputs)
    z0 = np.zeros(n)
    z0[:nx] = cl.plant_system.x0[0, :nx]
    if cl.lqg is not None:
        o = nx + cl.delay * cl.n_inputs + (cl.damping.n_state if cl.damping is not None else 0)
        z0[o:o + cl.lqg.n_state] = cl.lqg_x0
    return n, z0


def _at_rest_rates(cl):
    """The loop with the exact plant's sensor-rate step ε = 1 s where the start is at rest
    (module docstring: the rate reading is then linear in α̇ and exact to O(δ²))."""
    if cl.sensors.rate_eps is None:   # rates read exactly (a modal plant)
        return cl
    nv = (cl.plant.n_state - 1) // 2
    if np.any(cl.plant_system.x0[0, nv:2 * nv]):
        return cl
    return replace(cl, sensors=replace(cl.sensors, rate_eps=1.0))


def _jacobians(cl, z0: np.ndarray, d: float, t: float = 0.0):
    """Φ = ∂z_{k+1}/∂z_k (n, n), C = ∂T/∂z_k (P, n) of the controller's output torque and
    B = ∂z_{k+1}/∂T (n, P), by central differences of step ``d`` about ``z0`` at t_k = t
    (Φ = Φ_open + B C: the loop broken at the torque); and z_{k+1}(z0)."""
    n, P = z0.size, cl.n_inputs
    Z = np.repeat(z0[:, None], 2 * n + 2 * P + 1, axis=1)
    idx = np.arange(n)
    Z[idx, 2 * idx] += d
    Z[idx, 2 * idx + 1] -= d
    du = np.zeros((Z.shape[1], P))
    jdx = np.arange(P)
    du[2 * n + 2 * jdx, jdx] += d
    du[2 * n + 2 * jdx + 1, jdx] -= d
    torque: list = []
    with np.errstate(all="ignore"):
        out = sample_map(cl, Z, du, t, torque)
    T = torque[0]
    Phi = (out[:, 0:2 * n:2] - out[:, 1:2 * n:2]) / (2 * d)
    C = ((T[0:2 * n:2] - T[1:2 * n:2]) / (2 * d)).T
    B = (out[:, 2 * n:2 * n + 2 * P:2] - out[:, 2 * n + 1:2 * n + 2 * P:2]) / (2 * d)
    return Phi, C, B, out[:, -1]


def analyse(cl) -> LoopModes:
    """The linearised loop of a built closed loop ``cl`` (``build_chain_closed_loop``): Φ by
    central differences with steps δ and 2 δ (module docstring), each eigenvalue's shift by
    the feedback (``LoopModes.shift``)."""
    cl = _at_rest_rates(_quiet(cl))
    n, z0 = _state_size(cl)
    lams, shifts = [], []
    for d in (EPS, 2.0 * EPS):
        Phi, C, B, _ = _jacobians(cl, z0, d)
        if not np.all(np.isfinite(Phi)):
            raise ScenarioError("controller", "the sampled loop map is not finite at the start")
        lam = np.linalg.eigvals(Phi)
        lam = lam[np.argsort(-np.abs(lam), kind="stable")]
        mu = np.linalg.eigvals(Phi - B @ C)
        lams.append(lam)
        shifts.append(np.min(np.abs(lam[:, None] - mu[None, :]), axis=1))
    res = abs(abs(lams[0][0]) - abs(lams[1][0]))
    return LoopModes(lams[0], cl.h, n, float(res), shifts[0], shifts[1], lams[1])


@dataclass(frozen=True)
class RunGrowth:
    """The loop linearised along its own run (``along_run``): the spectral radius of the
    product of the sample-to-sample Jacobians over ``n_samples`` samples, as a growth per
    sample ``rate`` = ρ(Φ_N ⋯ Φ_1)^(1/N), with its resolution (steps δ and 2 δ)."""

    n_samples: int
    h: float
    rate: float
    resolution: float
    growth: float        # ρ(Φ_N ⋯ Φ_1): how much the worst small error grows over the span

    @property
    def band(self) -> float:
        return max(FLOOR, 10.0 * self.resolution)

    @property
    def verdict(self) -> str:
        r, band = self.rate, self.band
        return "unstable" if r > 1 + band else "marginal" if r >= 1 - band else "stable"


RUN_EPS = 1e-4


def along_run(cl, span: float) -> RunGrowth:
    """The loop linearised along its own noise-free run over the first ``span`` seconds
    (module docstring, "Along the run")."""
    cl = _quiet(cl, hold=False)
    n, z0 = _state_size(cl)
    N = max(1, int(round(span / cl.h)))
    rates, growths, dones = [], [], []
    for d in (RUN_EPS, 2.0 * RUN_EPS):
        z = z0.copy()
        prod, log_scale = np.eye(n), 0.0
        done = 0
        for k in range(N):
            Phi, _, _, z_next = _jacobians(cl, z, d, k * cl.h)
            if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(z_next))):
                break          # the run diverged: the span ends there
            prod = Phi @ prod
            nrm = float(np.max(np.abs(prod)))   # the product kept finite, its scale apart
            if nrm > 0 and np.isfinite(nrm):
                prod, log_scale = prod / nrm, log_scale + np.log(nrm)
            z = z_next
            done = k + 1
        log_g = np.log(max(float(np.max(np.abs(np.linalg.eigvals(prod)))), 1e-300)) + log_scale
        growths.append(float(np.exp(min(log_g, 700.0))))
        rates.append(float(np.exp(log_g / max(done, 1))))
        dones.append(done)
    if dones[0] == 0:
        raise ScenarioError("controller", "the sampled loop map is not finite at the start")
    return RunGrowth(dones[0], cl.h, rates[0], abs(rates[0] - rates[1]), growths[0])


def loop_warnings(cl, duration: float | None = None) -> list[str]:
    """A line for a closed loop that is linearly unstable on its plant (``analyse``), with the
    time small errors take to grow by e, t_e = h / ln ρ; against a run of ``duration`` [s]
    shorter than 5 t_e (a growth below e⁵ ≈ 150) it says the run will not show it."""
    lm = analyse(cl)
    if lm.verdict != "unstable":
        return []
    s = lm.s()[0]
    t_e = lm.h / float(np.log(lm.spectral_radius))
    tail = ("expect divergence" if duration is None or duration > 5.0 * t_e else
            f"too slow to show in this {duration:g} s run")
    return [f"controller: the sampled loop is linearly unstable on its plant (max|z| = "
            f"{lm.spectral_radius:.6g} at {abs(s):.4g} rad/s, flexsim loop): small errors "
            f"grow by e every {t_e:.3g} s; {tail}"]


def finish_loop(cl):
    """A built loop (``build_chain_closed_loop``) with the shapers of ``shaper.joint: loop``
    designed on the closed loop's own oscillatory modes (frequency and damping of the
    linearised loop with the references unshaped): every entry point builds closed loops so
    (``flexsim.system``)."""
    from flexsim.controllers.shapers import ShapedReference, convolve, impulses

    if not any(getattr(fn, "pending", False) for fn in cl.references):
        return cl
    bare = replace(cl, references=tuple(getattr(fn, "base", fn) for fn in cl.references))
    w, z = analyse(bare).oscillatory()
    # elastic mode k of the loop: the loop mode nearest the plant's k-th locked-joint frequency
    # (the loop's other oscillatory modes, e.g. the rigid arm under its gains, are not shaped)
    w_plant = cl.plant_frequencies("locked")
    refs = []
    for fn in cl.references:
        if not getattr(fn, "pending", False):
            refs.append(fn)
            continue
        sh, key = fn.shaper, fn.key
        bad = [k for k in sh.modes if k > min(w.size, w_plant.size)]
        if bad:
            raise ScenarioError(key + ".modes", f"mode {bad[0]} is above the closed loop's "
                                                f"{min(w.size, w_plant.size)} elastic mode(s)")
        pick = [int(np.argmin(np.abs(np.log(w / w_plant[k - 1])))) for k in sh.modes]
        om = [float(w[i]) for i in pick]
        ze = [float(min(max(z[i], 0.0), 0.9)) for i in pick]
        A, t = convolve([impulses(sh.kind, a, b) for a, b in zip(om, ze)])
        refs.append(ShapedReference(fn.base, A, t, tuple(om)))
    return replace(cl, references=tuple(refs))


