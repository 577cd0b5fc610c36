"""The beam–wave–damper system as a full finite-element model in OpenSees (no modal truncation).

The same physics as :mod:`psmeid_ros.model.plant` (docs/physics.md), built from the same
:class:`~psmeid_ros.params.physics.PlantParams`, but solved by an independent engine on every
degree of freedom of the mesh:

- **Hull**: ``elasticBeamColumn`` elements (2-D, linear transformation) with consistent mass
  (``-cMass``), nodes at x_i = i L / n_elements. The pin at x = 0 fixes the vertical and
  axial displacement; every other node's axial DOF is fixed too (the loads are transverse and
  the transformation linear, so the axial motion is decoupled and only the bending DOFs
  remain, as in the project's beam).
- **Masses**: m_w, m_c and m_d are nodal masses on nodes of their own, moving vertically.
- **Springs**: k_w (+ c_w) from the ground to m_w, k_ps between m_c and m_d, k_d (+ c_d) from
  m_d to the ground: ``zeroLength`` elements with ``Elastic`` materials.
- **One-sided contacts** (Eqs. 5–6): a ``zeroLength`` element between the hull node at x_w
  and m_w (deformation u_hull − x, the wave gap) and one between the hull node at x_d and m_c
  (deformation y − u_hull, the damper gap), each with an ``Elastic`` material of zero
  stiffness in tension and k_cw / k_cd in compression: the stiffness is compression-only
  inside OpenSees' Newton iteration, so the contact state at the end of every step is the
  converged one. The damping term c (u̇ difference) acts only while the gap is closed: the
  material's ``eta`` is switched between c and 0 before each step from the committed gap
  (a change of contact state inside a step keeps the damping of the step's start for that
  one step).
- **Switch**: the pre-strained spring is k_ps between m_c and m_d plus the force pair
  k_ps x_ps (+ on m_d, − on m_c) that the switch cancels while it holds (Eq. 8 with f_t):
  the pair steps on at the release time.
- **Gravity** (Eq. 7): m_beam g down as a point force on the node at L/2; on m_c and m_d
  too with ``damper_gravity``.
- **Damping**: Rayleigh on the beam elements. The project's convention (elastic modes only,
  ``rayleigh="elastic"``): C = α M + β K minus α (M φ₀)(M φ₀)ᵀ, φ₀ the mass-normalised rigid
  rotation, so the rigid mode stays undamped. The rank-one part is a nodal load
  α (M φ₀) s with s = (M φ₀)ᵀ u̇, s taken linearly extrapolated from the two previous steps
  (its change over a step is tiny against the terms OpenSees treats implicitly).
  ``rayleigh="standard"`` keeps αM + βK (it also brakes the rigid rotation).
- **Initial state**: the rigid rotation u̇ = −ω0 x, θ̇ = −ω0 on every beam node, m_c and m_d
  at the hull's velocity at x_d, m_w at rest with zero gap.
- **Time integration**: Newmark average acceleration (γ = 1/2, β = 1/4) at a fixed step, with
  Newton iterations. Newmark starts from the nodes' accelerations (zero at t = 0, where the
  loads are zero too); the force steps (gravity at t = 0, the switch's pair at the release)
  are each entered with a first step of 1e-12 s so that the following full step starts from
  the accelerations the new loads cause, as a force step needs.

Units SI; displacement positive up.
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.params.physics import PlantParams

__all__ = ["FemHistory", "FemUnavailableError", "eigenfrequencies", "opensees", "simulate_fem"]

FloatArray = NDArray[np.float64]

#: Length of the first step after a force step (gravity at t = 0, the release), s.
ENTRY_STEP = 1e-12
#: Newton convergence: norm of the unbalanced force, N (the loads are ~100 N; a linear step
#: converges in one iteration to rounding, ~1e-7 of this), and the iteration limit.
NEWTON_TOL = 1e-6
NEWTON_MAX_ITER = 50

_GROUND, _WAVE, _CONTACT, _DAMPER = 10_000, 10_001, 10_002, 10_003
_E_WAVE_SPRING, _E_WAVE_CONTACT, _E_DAMPER_CONTACT, _E_PS, _E_DAMPER_SPRING = (
    10_001,
    10_002,
    10_003,
    10_004,
    10_005,
)
_P_WAVE_ETA, _P_DAMPER_ETA, _P_RIGID = 1, 2, 100
_PAT_GRAVITY, _PAT_RELEASE, _PAT_RIGID = 1, 2, 3

_OPS: ModuleType | None = None


class FemUnavailableError(RuntimeError):
    """openseespy is missing or cannot be loaded."""


def opensees() -> ModuleType:
    """``openseespy.opensees``, its bundled ``libblas.so.3`` loaded first (the bundled LAPACK
    needs it and does not find it by itself).

    Raises:
        FemUnavailableError: openseespy is not installed or does not load.
    """
    global _OPS  # noqa: PLW0603  (the interpreter module loads once per process)
    if _OPS is not None:
        return _OPS
    if importlib.util.find_spec("openseespy") is None:
        raise FemUnavailableError(
            "the full-FEM validation needs openseespy: pip install -e '.[dev]' "
            "(pyproject.toml pins it)"
        )
    if sys.platform.startswith("linux"):
        spec = importlib.util.find_spec("openseespylinux")
        if spec is not None and spec.submodule_search_locations:
            blas = Path(next(iter(spec.submodule_search_locations))) / "lib" / "libblas.so.3"
            if blas.exists():
                ctypes.CDLL(str(blas), mode=ctypes.RTLD_GLOBAL)
    try:
        import openseespy.opensees as ops
    except (ImportError, RuntimeError, OSError) as exc:
        raise FemUnavailableError(f"openseespy is installed but does not load: {exc}") from exc
    _OPS = ops
    return ops


@dataclass(frozen=True)
class FemHistory:
    """The full-FEM run at every step instant t_k = k dt (SI).

    Attributes:
        t: step instants, s (the t = 0 row is the state after the 1e-12 s entry step: the
            accelerations with gravity on).
        tip_displacement, tip_velocity, tip_acceleration: the hull at x = L.
        wave_force: the wave contact's compression, N.
        damper_velocity: m_d's velocity, m/s (0 without a damper).
        release_time: when the switch's force pair stepped on, s (None: never).
        n_elements, dt: the mesh and the step.
    """

    t: FloatArray
    tip_displacement: FloatArray
    tip_velocity: FloatArray
    tip_acceleration: FloatArray
    wave_force: FloatArray
    damper_velocity: FloatArray
    release_time: float | None
    n_elements: int
    dt: float


def _node_at(x: float, L: float, n_elements: int, what: str) -> int:
    """Tag of the beam node at x (nodes 1 .. n_elements + 1 from the hinge)."""
    k = x * n_elements / L
    if abs(k - round(k)) > 1e-9:
        raise ValueError(
            f"{what} at x = {x:g} m is not on a node of the {n_elements}-element mesh "
            f"(nodes every {L / n_elements:g} m)"
        )
    return round(k) + 1


def _beam(ops: ModuleType, p: PlantParams, n_elements: int) -> list[int]:
    """Build the hull: nodes 1 .. n+1, pinned at node 1; returns the element tags."""
    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 3)
    for i in range(n_elements + 1):
        ops.node(i + 1, i * p.L / n_elements, 0.0)
        ops.fix(i + 1, 1, 1 if i == 0 else 0, 0)
    ops.geomTransf("Linear", 1)
    inertia = p.width * p.thickness**3 / 12.0
    rho_a = p.rho * p.area
    eles = []
    for e in range(n_elements):
        ops.element(
            "elasticBeamColumn",
            e + 1,
            e + 1,
            e + 2,
            p.area,
            p.E,
            inertia,
            1,
            "-mass",
            rho_a,
            "-cMass",
        )
        eles.append(e + 1)
    return eles


def eigenfrequencies(params: PlantParams, n_elements: int, n_modes: int) -> FloatArray:
    """The n_modes lowest natural frequencies of the OpenSees hull alone, Hz (rigid: 0)."""
    ops = opensees()
    _beam(ops, params, n_elements)
    lam = np.array(ops.eigen("-genBandArpack", n_modes), dtype=np.float64)
    ops.wipe()
    return np.sqrt(np.clip(lam, 0.0, None)) / (2.0 * math.pi)


def _rigid_mode_load(p: PlantParams, n_elements: int) -> FloatArray:
    """M φ₀ as nodal loads (w, θ per node, shape (n+1, 2)): the consistent load of the
    distributed inertia ρA c x of the mass-normalised rigid rotation w = c x
    (c = √(3 / (m_beam L²)), so that φ₀ᵀ M φ₀ = ∫ ρA (c x)² dx = 1)."""
    c = math.sqrt(3.0 / (p.m_beam * p.L**2))
    rho_a = p.rho * p.area
    le = p.L / n_elements
    g = np.zeros((n_elements + 1, 2))
    for e in range(n_elements):
        q1, q2 = rho_a * c * e * le, rho_a * c * (e + 1) * le
        g[e, 0] += le * (7 * q1 + 3 * q2) / 20.0
        g[e, 1] += le**2 * (3 * q1 + 2 * q2) / 60.0
        g[e + 1, 0] += le * (3 * q1 + 7 * q2) / 20.0
        g[e + 1, 1] += -(le**2) * (2 * q1 + 3 * q2) / 60.0
    g[0, 0] = 0.0  # the pinned w_0 carries no load
    return g


def _vertical(ops: ModuleType, tag: int, x: float, mass: float) -> None:
    ops.node(tag, x, 0.0)
    ops.fix(tag, 1, 0, 1)
    ops.mass(tag, 0.0, mass, 0.0)


def _spring(
    ops: ModuleType, ele: int, mat: int, i: int, j: int, k: float, c: float, k_neg: float
) -> None:
    """zeroLength from node i to node j (deformation u_j − u_i, vertical) with stiffness k in
    tension, k_neg in compression and damping c."""
    ops.uniaxialMaterial("Elastic", mat, k, c, k_neg)
    ops.element("zeroLength", ele, i, j, "-mat", mat, "-dir", 2)


def simulate_fem(
    params: PlantParams,
    *,
    n_elements: int = 48,
    dt: float = 1e-6,
    release_time: float | None = None,
    wave_contact: bool = True,
    rayleigh: str = "elastic",
) -> FemHistory:
    """Integrate the full FEM over [0, t_end] and return every step.

    Args:
        params: the project's parameters (F_w resolved; ``zeta`` 0 and ``wave_gap`` 0: a
            constant modal ratio has no element form, and the wave mass starts in contact).
        n_elements: beam elements (x_w, x_d and L/2 must be nodes).
        dt: Newmark step, s (t_end and release_time are hit exactly).
        release_time: when the switch opens, s (psmeid only; None: it never does). Pass the
            instant the project's own run reports, so that both release together.
        wave_contact: False gives the slam-free reference motion (no wave contact).
        rayleigh: "elastic" (the project's convention: the rigid mode undamped) or
            "standard" (αM + βK).
    """
    if params.zeta != 0.0:
        raise ValueError("the full FEM has Rayleigh damping only: set zeta to 0")
    if params.wave_gap != 0.0:
        raise ValueError("the full FEM starts with the wave in contact: set wave_gap to 0")
    if isinstance(params.F_w, str):
        raise ValueError("resolve F_w = 'measured' first (model.simulate.resolve_params)")
    if rayleigh not in ("elastic", "standard"):
        raise ValueError(f"rayleigh must be 'elastic' or 'standard', got {rayleigh!r}")
    ops = opensees()
    p = params
    eles = _beam(ops, p, n_elements)
    n_tip = n_elements + 1
    n_w = _node_at(p.x_w_eff, p.L, n_elements, "x_w")
    n_d = _node_at(p.x_d_eff, p.L, n_elements, "x_d")
    n_g = _node_at(p.L / 2.0, p.L, n_elements, "the centre of mass")
    has_damper = p.damper != "none"
    ops.node(_GROUND, p.x_w_eff, 0.0)
    ops.fix(_GROUND, 1, 1, 1)
    _vertical(ops, _WAVE, p.x_w_eff, p.m_w)
    _spring(ops, _E_WAVE_SPRING, 4, _GROUND, _WAVE, p.k_w, p.c_w, p.k_w)
    if wave_contact:
        _spring(ops, _E_WAVE_CONTACT, 1, _WAVE, n_w, 0.0, p.c_cw, p.k_cw)
    if has_damper:
        _vertical(ops, _CONTACT, p.x_d_eff, p.m_c)
        _vertical(ops, _DAMPER, p.x_d_eff, p.m_d_eff)
        _spring(ops, _E_DAMPER_CONTACT, 2, n_d, _CONTACT, 0.0, p.c_cd, p.k_cd)
        _spring(ops, _E_PS, 3, _CONTACT, _DAMPER, p.k_ps_eff, 0.0, p.k_ps_eff)
        if p.k_d or p.c_d:
            _spring(ops, _E_DAMPER_SPRING, 5, _GROUND, _DAMPER, p.k_d, p.c_d, p.k_d)

    # initial state: the rigid rotation about the hinge; the damper moves with the hull
    for i in range(n_elements + 1):
        x = i * p.L / n_elements
        if i:
            ops.setNodeVel(i + 1, 2, -p.omega0 * x, "-commit")
        ops.setNodeVel(i + 1, 3, -p.omega0, "-commit")
    if has_damper:
        for tag in (_CONTACT, _DAMPER):
            ops.setNodeVel(tag, 2, -p.omega0 * p.x_d_eff, "-commit")

    ops.timeSeries("Constant", 1)
    ops.pattern("Plain", _PAT_GRAVITY, 1)
    ops.load(n_g, 0.0, -p.m_beam * p.g, 0.0)
    if has_damper and p.damper_gravity:
        ops.load(_CONTACT, 0.0, -p.m_c * p.g, 0.0)
        ops.load(_DAMPER, 0.0, -p.m_d_eff * p.g, 0.0)
    f_pair = p.k_ps_eff * p.x_ps_eff
    released = has_damper and p.damper == "psmeid" and release_time is not None
    if released:
        assert release_time is not None
        snapped = round(release_time / dt) * dt
        if abs(snapped - release_time) < 1e-6 * dt:
            release_time = snapped
        ops.timeSeries(
            "Path",
            2,
            "-time",
            0.0,
            release_time,
            release_time + ENTRY_STEP,
            10.0 * p.t_end + 1.0,
            "-values",
            0.0,
            0.0,
            1.0,
            1.0,
        )
        ops.pattern("Plain", _PAT_RELEASE, 2)
        ops.load(_DAMPER, 0.0, f_pair, 0.0)
        ops.load(_CONTACT, 0.0, -f_pair, 0.0)

    alpha, beta = p.rayleigh_alpha, p.rayleigh_beta
    if alpha or beta:
        ops.region(1, "-ele", *eles, "-rayleigh", alpha, beta, 0.0, 0.0)
    rigid = _rigid_mode_load(p, n_elements) if (alpha and rayleigh == "elastic") else None
    if rigid is not None:
        # one load per beam DOF, its value updated before every step through a parameter
        ops.timeSeries("Constant", 3)
        ops.pattern("Plain", _PAT_RIGID, 3)
        for i in range(n_elements + 1):
            ops.load(i + 1, 0.0, 0.0, 0.0)
            for j, dof in enumerate(("2", "3")):
                ops.parameter(
                    _P_RIGID + 2 * i + j, "loadPattern", _PAT_RIGID, "loadAtNode", i + 1, dof
                )

    ops.constraints("Plain")
    ops.numberer("RCM")
    ops.system("BandGeneral")
    ops.test("NormUnbalance", NEWTON_TOL, NEWTON_MAX_ITER)
    ops.algorithm("Newton")
    ops.integrator("Newmark", 0.5, 0.25)
    ops.analysis("Transient")

    n_steps = round(p.t_end / dt)
    if abs(n_steps * dt - p.t_end) > 1e-9 * p.t_end:
        raise ValueError(f"t_end = {p.t_end:g} s is not a whole number of steps of {dt:g} s")
    grid = np.arange(n_steps + 1, dtype=np.float64) * dt
    # step ends: the grid, an entry step at 0 and at the release, and the release itself
    ends = [ENTRY_STEP, *grid[1:].tolist()]
    if released:
        assert release_time is not None
        ends += [release_time, release_time + ENTRY_STEP]
    ends = sorted(set(ends))
    record = set(grid[1:].tolist())

    c_w = p.c_cw if wave_contact else 0.0
    c_d = p.c_cd if has_damper else 0.0
    if c_w:
        ops.parameter(_P_WAVE_ETA, "element", _E_WAVE_CONTACT, "material", "1", "eta")
    if c_d:
        ops.parameter(_P_DAMPER_ETA, "element", _E_DAMPER_CONTACT, "material", "1", "eta")
    eta_on = {_P_WAVE_ETA: True, _P_DAMPER_ETA: True}

    def gaps() -> tuple[float, float]:
        gap_w = ops.nodeDisp(n_w, 2) - ops.nodeDisp(_WAVE, 2) if wave_contact else 1.0
        gap_d = ops.nodeDisp(_CONTACT, 2) - ops.nodeDisp(n_d, 2) if has_damper else 1.0
        return gap_w, gap_d

    def switch(tag: int, c: float, closed: bool) -> None:
        if c and eta_on[tag] != closed:
            ops.updateParameter(tag, c if closed else 0.0)
            eta_on[tag] = closed

    def s_rigid() -> float:
        assert rigid is not None
        return sum(
            rigid[i, 0] * ops.nodeVel(i + 1, 2) + rigid[i, 1] * ops.nodeVel(i + 1, 3)
            for i in range(n_elements + 1)
        )

    rows: list[tuple[float, ...]] = []

    def sample(t: float) -> None:
        gap_w, _ = gaps()
        f_w = 0.0
        if wave_contact and gap_w <= 0.0:
            f_w = -(p.k_cw * gap_w + p.c_cw * (ops.nodeVel(n_w, 2) - ops.nodeVel(_WAVE, 2)))
        rows.append(
            (
                t,
                ops.nodeDisp(n_tip, 2),
                ops.nodeVel(n_tip, 2),
                ops.nodeAccel(n_tip, 2),
                f_w,
                ops.nodeVel(_DAMPER, 2) if has_damper else 0.0,
            )
        )

    s_prev = s_now = s_rigid() if rigid is not None else 0.0
    t_prev = t_now = 0.0
    for end in ends:
        gap_w, gap_d = gaps()
        switch(_P_WAVE_ETA, c_w, gap_w <= 0.0)
        switch(_P_DAMPER_ETA, c_d, gap_d <= 0.0)
        if rigid is not None:
            # s at the step's end, extrapolated linearly from the last two step ends
            slope = (s_now - s_prev) / (t_now - t_prev) if t_now > t_prev else 0.0
            s_pred = s_now + slope * (end - t_now)
            for k, value in enumerate((alpha * s_pred) * rigid.ravel()):
                ops.updateParameter(_P_RIGID + k, float(value))
        if ops.analyze(1, end - t_now) != 0:
            ops.wipe()
            raise RuntimeError(f"full FEM: Newton did not converge in the step ending {end:g} s")
        t_prev, t_now = t_now, end
        if rigid is not None:
            s_prev, s_now = s_now, s_rigid()
        if end == ENTRY_STEP:
            sample(0.0)
        elif end in record:
            sample(end)
    ops.wipe()
    data = np.array(rows, dtype=np.float64)
    return FemHistory(
        t=grid,
        tip_displacement=data[:, 1],
        tip_velocity=data[:, 2],
        tip_acceleration=data[:, 3],
        wave_force=data[:, 4],
        damper_velocity=data[:, 5],
        release_time=release_time if released else None,
        n_elements=n_elements,
        dt=dt,
    )
