"""The beam–wave–damper plant in state-space form (paper Eqs. 2–8, 13).

State vector s (SI), n = n_modes::

    s[0:n]      q      modal coordinates, m*sqrt(kg)
    s[n:2n]     q_dot  modal velocities
    s[2n]       x      wave-mass displacement, m (+up; below the hull at x_w)
    s[2n+1]     x_dot
    s[2n+2]     y      contact-mass displacement, m (+up; on top of the hull at x_d)
    s[2n+3]     y_dot
    s[2n+4]     z      damper-mass displacement, m (+up; z - y = 0 with the spring cocked)
    s[2n+5]     z_dot

Hull displacement u(x) = phi(x) @ q. Contact laws (Eqs. 5, 6, one-sided, kept exactly as
the paper writes them: with damping the force can change sign while the gap is closed)::

    f_w = k_cw (u_w - x) + c_cw (u_w' - x')   if u_w - x <= 0 else 0
    f_d = k_cd (y - u_d) + c_cd (y' - u_d')   if y - u_d <= 0 else 0
    f_ps = k_ps (z - y - x_ps)                (Eq. 8)
    f_t  = k_ps x_ps while the switch holds, 0 after release (psmeid only)

    q''  + 2 zeta_i w q' + w^2 q = phi_d f_d - phi_w f_w - F_g            (Eq. 13)

F_g, the weight's modal force: phi(L/2) m_beam g (``gravity = 'point'``, Eq. 7) or
Phi^T f_q rho A g with f_q the consistent load vector of a uniform unit load
(``gravity = 'distributed'``).

zeta_i = zeta + rayleigh_alpha/(2 w_i) + rayleigh_beta w_i/2 on the elastic modes
(:meth:`PlantParams.modal_damping_coefficients`); the rigid mode is undamped with
``rayleigh_form = 'elastic'`` and gets 2 zeta_0 w_0 = rayleigh_alpha with ``'standard'``
(C = alpha M + beta K on every mode).
    m_d z'' + c_d z' + k_d z + f_ps + f_t = 0                              (Eq. 2)
    m_c y'' + f_d - f_ps - f_t = 0                                         (Eq. 3)
    m_w x'' + c_w x' + k_w (x + wave_gap) - f_w = 0                        (Eq. 4)

``wave_gap`` (default 0, the paper's case) lowers the wave's rest level: the wave mass
starts at rest at x = -wave_gap and the slam happens when the falling hull reaches it.

Reported contact forces are compressions (> 0 while bodies push on each other):
``wave_force = -f_w`` and ``damper_force = -f_d``.

Between contact changes the system is affine, s' = A_c s + b_c, for the four contact
configurations c = (wave in contact, damper in contact); :meth:`Plant.affine` builds them
and :func:`stability_limit` bounds the DP5 step from their eigenvalues.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.model.beam import BeamModes, modal_reduction, uniform_load_vector
from psmeid_ros.model.dp5 import stability_function
from psmeid_ros.params.physics import PlantParams, register_dynamics

__all__ = ["Plant", "butterworth_chain", "fastest_dynamics", "stability_limit"]

FloatArray = NDArray[np.float64]

#: |R(h lambda)| above 1 + this counts as unstable (the imaginary axis is ~1e-10 stable).
_STAB_TOL = 1e-9


@dataclass(frozen=True)
class StateIndex:
    """Positions in the state vector for n modes and an anti-alias chain of order
    ``n_filter`` on each of the two sensed channels (0: no chain)."""

    n: int
    n_filter: int = 0

    @property
    def fa(self) -> int:
        """First state of the tip-acceleration channel's anti-alias filter."""
        return 2 * self.n + 6

    @property
    def ff(self) -> int:
        """First state of the wave-force channel's anti-alias filter."""
        return 2 * self.n + 6 + self.n_filter

    @property
    def x(self) -> int:
        return 2 * self.n

    @property
    def y(self) -> int:
        return 2 * self.n + 2

    @property
    def z(self) -> int:
        return 2 * self.n + 4

    @property
    def size(self) -> int:
        return 2 * self.n + 6 + 2 * self.n_filter


def butterworth_chain(order: int, corner_hz: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(A, B, C) of the analog Butterworth low-pass of ``order`` with its -3 dB corner at
    ``corner_hz``: x' = A x + B u, y = C x, unit DC gain.

    Realised as a cascade of sections in well-scaled states (no ω_c^n coefficients): a
    pole pair of damping ζ_k = sin(π (2k + 1) / (2 order)) is ω_c² / (s² + 2ζ_k ω_c s + ω_c²)
    on states (y_k, y_k'/ω_c); an odd order adds ω_c / (s + ω_c). Each section is driven
    by the previous one's output; y is the last one's.
    """
    wc = 2.0 * math.pi * corner_hz
    A = np.zeros((order, order))
    B = np.zeros(order)
    C = np.zeros(order)
    prev: int | None = None  # state holding the previous section's output
    j = 0
    for k in range(order // 2):
        zeta = math.sin(math.pi * (2 * k + 1) / (2 * order))
        A[j, j + 1] = wc
        A[j + 1, j] = -wc
        A[j + 1, j + 1] = -2.0 * zeta * wc
        if prev is None:
            B[j + 1] = wc
        else:
            A[j + 1, prev] += wc
        prev = j
        j += 2
    if order % 2:
        A[j, j] = -wc
        if prev is None:
            B[j] = wc
        else:
            A[j, prev] += wc
        prev = j
    if prev is not None:
        C[prev] = 1.0
    return A, B, C


class Plant:
    """Model matrices and right-hand side for one parameter set.

    Args:
        params: validated parameters (F_w must not be 'measured'; resolve it first).
        modes: precomputed beam modes (optional; built from params otherwise).
        wave_contact: False disables the wave contact (slam-free reference motion).
    """

    def __init__(
        self, params: PlantParams, modes: BeamModes | None = None, *, wave_contact: bool = True
    ) -> None:
        self.p = params
        #: False gives the slam-free reference motion (same initial state, no wave contact).
        self.wave_contact = wave_contact
        self.modes = modes or modal_reduction(
            params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
        )
        self.idx = StateIndex(params.n_modes, params.sensor_filter_order)
        #: the sensor chain's anti-alias low-pass (A, B, C), the same on both channels
        self.chain = butterworth_chain(params.sensor_filter_order, params.sensor_filter_hz)
        self.omega = self.modes.omega
        #: modal damping coefficients 2 zeta_i w_i, 1/s (zeta, Rayleigh alpha/beta; the rigid
        #: mode: 0, or alpha with rayleigh_form 'standard')
        coeffs = params.modal_damping_coefficients([float(w) for w in self.omega])
        self.modal_c: FloatArray = np.array(coeffs, dtype=np.float64)
        self.phi_w = self.modes.shape_at(params.x_w_eff)
        self.phi_d = self.modes.shape_at(params.x_d_eff)
        #: shape at L/2 and the hull's weight m_beam g, N (the point force of Eq. 7)
        self.phi_g = self.modes.shape_at(params.L / 2.0)
        self.f_g = params.m_beam * params.g
        #: modal force of the hull's weight (acting down), N/sqrt(kg): the point force
        #: m_beam g at L/2 (Eq. 7), or the consistent load of rho A g along the beam
        self.weight_modal: FloatArray = (
            self.modes.phi.T
            @ uniform_load_vector(params.L, params.n_elements)
            * (params.rho * params.area * params.g)
            if params.gravity == "distributed"
            else self.phi_g * self.f_g
        )
        self.phi_tip = self.modes.shape_at(params.L)
        self.has_damper = params.damper != "none"
        self.k_ps = params.k_ps_eff
        self.x_ps = params.x_ps_eff
        self.m_d = params.m_d_eff
        #: Holding force of the switch while closed, N (0 for pmeid/none).
        self.f_hold = self.k_ps * self.x_ps if params.damper == "psmeid" else 0.0
        self.g_damper = params.g if params.damper_gravity else 0.0

    # ------------------------------------------------------------------ state
    def initial_state(self) -> FloatArray:
        """State at t = 0: rigid rotation -omega0*x about the hinge, wave mass ``wave_gap`` below.

        Modal velocities are Phi^T M u_dot0 for the nodal rigid-rotation field; damper masses
        move with the hull at x_d (docs/physics.md), the wave mass rests at the hull's position.
        """
        p, i = self.p, self.idx
        n_el = p.n_elements
        xs = np.linspace(0.0, p.L, n_el + 1)
        nodal = np.empty(2 * (n_el + 1))
        nodal[0::2] = -p.omega0 * xs
        nodal[1::2] = -p.omega0
        qd = self.modes.phi.T @ self.modes.M @ nodal[1:]
        s = np.zeros(i.size)
        s[i.n : 2 * i.n] = qd
        s[i.x] = -p.wave_gap  # the wave mass rests at its (lowered) rest level
        if self.has_damper:
            s[i.y + 1] = self.phi_d @ qd
            s[i.z + 1] = self.phi_d @ qd
        if i.n_filter:
            # the sensors were on before the slam: each filter in its steady state at the
            # initial acceleration and force (unit DC gain: x = -A^-1 B u0)
            a0, f0 = self.sensed(s, switch_closed=True)
            Af, Bf, _ = self.chain
            x1 = -np.linalg.solve(Af, Bf)
            s[i.fa : i.ff] = x1 * a0
            s[i.ff : i.size] = x1 * f0
        return s

    def sensed(self, s: FloatArray, switch_closed: bool) -> tuple[float, float]:
        """(tip acceleration [m/s^2], wave-force compression [N]) at state s before the
        sensor chain: the anti-alias filters' inputs."""
        i = self.idx
        f_w = self.forces(s, switch_closed)[0]
        ds = self._rhs_physical(s, switch_closed)
        return float(self.phi_tip @ ds[i.n : 2 * i.n]), -f_w

    # ---------------------------------------------------- reference right-hand side
    def forces(self, s: FloatArray, switch_closed: bool) -> tuple[float, float, float, float]:
        """(f_w, f_d, f_ps, f_t) of the paper's Eqs. 5, 6, 8 (paper signs), N."""
        i = self.idx
        q, qd = s[: i.n], s[i.n : 2 * i.n]
        u_w, v_w = self.phi_w @ q, self.phi_w @ qd
        gap_w = u_w - s[i.x]
        contact = self.wave_contact and gap_w <= 0.0
        f_w = self.p.k_cw * gap_w + self.p.c_cw * (v_w - s[i.x + 1]) if contact else 0.0
        if not self.has_damper:
            return float(f_w), 0.0, 0.0, 0.0
        u_d, v_d = self.phi_d @ q, self.phi_d @ qd
        gap_d = s[i.y] - u_d
        f_d = self.p.k_cd * gap_d + self.p.c_cd * (s[i.y + 1] - v_d) if gap_d <= 0.0 else 0.0
        f_ps = self.k_ps * (s[i.z] - s[i.y] - self.x_ps)
        f_t = self.f_hold if switch_closed else 0.0
        return float(f_w), float(f_d), float(f_ps), f_t

    def rhs(self, s: FloatArray, switch_closed: bool) -> FloatArray:
        """ds/dt, the plain formula of the module docstring (the reference for fast paths),
        with the sensor chain's filters driven by the tip acceleration and wave force."""
        i = self.idx
        out = self._rhs_physical(s, switch_closed)
        if i.n_filter:
            Af, Bf, _ = self.chain
            f_w = self.forces(s, switch_closed)[0]
            a_tip = float(self.phi_tip @ out[i.n : 2 * i.n])
            out[i.fa : i.ff] = Af @ s[i.fa : i.ff] + Bf * a_tip
            out[i.ff : i.size] = Af @ s[i.ff : i.size] - Bf * f_w
        return out

    def _rhs_physical(self, s: FloatArray, switch_closed: bool) -> FloatArray:
        """ds/dt of the beam, wave and damper (the filter states' rows left 0)."""
        p, i = self.p, self.idx
        f_w, f_d, f_ps, f_t = self.forces(s, switch_closed)
        q, qd = s[: i.n], s[i.n : 2 * i.n]
        out = np.zeros_like(s)
        out[: i.n] = qd
        out[i.n : 2 * i.n] = (
            -self.modal_c * qd
            - self.omega**2 * q
            + self.phi_d * f_d
            - self.phi_w * f_w
            - self.weight_modal
        )
        out[i.x] = s[i.x + 1]
        out[i.x + 1] = (-p.c_w * s[i.x + 1] - p.k_w * (s[i.x] + p.wave_gap) + f_w) / p.m_w
        if self.has_damper:
            out[i.y] = s[i.y + 1]
            out[i.y + 1] = (-f_d + f_ps + f_t) / p.m_c - self.g_damper
            out[i.z] = s[i.z + 1]
            out[i.z + 1] = (
                -p.c_d * s[i.z + 1] - p.k_d * s[i.z] - f_ps - f_t
            ) / self.m_d - self.g_damper
        return out

    def gaps(self, s: FloatArray) -> tuple[float, float]:
        """(wave gap u_w - x, damper gap y - u_d), m; contact while <= 0."""
        g = self.gap_rows @ s + self.gap_offset
        return float(g[0]), float(g[1])

    def config(self, s: FloatArray) -> tuple[bool, bool]:
        """Contact configuration (wave in contact, damper in contact) at state s."""
        gap_w, gap_d = self.gaps(s)
        return gap_w <= 0.0, self.has_damper and gap_d <= 0.0

    # ------------------------------------------------------------- affine form
    @cached_property
    def gap_offset(self) -> FloatArray:
        """g0 with (gap_w, gap_d) = G @ s + g0: a contact that cannot close has gap 1 m."""
        return np.array([0.0 if self.wave_contact else 1.0, 0.0 if self.has_damper else 1.0])

    @cached_property
    def gap_rows(self) -> FloatArray:
        """G with (gap_w, gap_d) = G @ s + gap_offset, shape (2, size)."""
        i = self.idx
        G = np.zeros((2, i.size))
        if self.wave_contact:
            G[0, : i.n] = self.phi_w
            G[0, i.x] = -1.0
        if self.has_damper:
            G[1, : i.n] = -self.phi_d
            G[1, i.y] = 1.0
        return G

    def affine(
        self, wave: bool, damper: bool, switch_closed: bool
    ) -> tuple[FloatArray, FloatArray]:
        """(A, b) with ds/dt = A s + b in the given contact configuration."""
        p, i = self.p, self.idx
        n = i.n
        size = i.size
        Amat = np.zeros((size, size))
        b = np.zeros(size)
        Amat[:n, n : 2 * n] = np.eye(n)
        Amat[n : 2 * n, :n] = -np.diag(self.omega**2)
        Amat[n : 2 * n, n : 2 * n] = -np.diag(self.modal_c)
        b[n : 2 * n] = -self.weight_modal
        # f_w = fw_row @ s (paper sign) while in contact.
        fw_row = np.zeros(size)
        if wave and self.wave_contact:
            fw_row[:n] = p.k_cw * self.phi_w
            fw_row[n : 2 * n] = p.c_cw * self.phi_w
            fw_row[i.x] = -p.k_cw
            fw_row[i.x + 1] = -p.c_cw
        Amat[n : 2 * n] += -np.outer(self.phi_w, fw_row)
        Amat[i.x, i.x + 1] = 1.0
        Amat[i.x + 1] = fw_row / p.m_w
        Amat[i.x + 1, i.x] += -p.k_w / p.m_w
        b[i.x + 1] = -p.k_w * p.wave_gap / p.m_w
        Amat[i.x + 1, i.x + 1] += -p.c_w / p.m_w
        if self.has_damper:
            fd_row = np.zeros(size)
            if damper:
                fd_row[:n] = -p.k_cd * self.phi_d
                fd_row[n : 2 * n] = -p.c_cd * self.phi_d
                fd_row[i.y] = p.k_cd
                fd_row[i.y + 1] = p.c_cd
            fps_row = np.zeros(size)
            fps_row[i.z] = self.k_ps
            fps_row[i.y] = -self.k_ps
            fps_const = -self.k_ps * self.x_ps
            f_t = self.f_hold if switch_closed else 0.0
            Amat[n : 2 * n] += np.outer(self.phi_d, fd_row)
            Amat[i.y, i.y + 1] = 1.0
            Amat[i.y + 1] = (-fd_row + fps_row) / p.m_c
            b[i.y + 1] = (fps_const + f_t) / p.m_c - self.g_damper
            Amat[i.z, i.z + 1] = 1.0
            Amat[i.z + 1] = -fps_row / self.m_d
            Amat[i.z + 1, i.z] += -p.k_d / self.m_d
            Amat[i.z + 1, i.z + 1] += -p.c_d / self.m_d
            b[i.z + 1] = (-fps_const - f_t) / self.m_d - self.g_damper
        if i.n_filter:
            # the chain's filters: inputs a_tip = phi_tip (A s + b) (the beam rows, which
            # do not read the filter states) and the wave compression -f_w
            Af, Bf, _ = self.chain
            a_row = self.phi_tip @ Amat[n : 2 * n]
            a_const = float(self.phi_tip @ b[n : 2 * n])
            fa, ff = i.fa, i.ff
            Amat[fa:ff, fa:ff] = Af
            Amat[fa:ff] += np.outer(Bf, a_row)
            b[fa:ff] += Bf * a_const
            Amat[ff:size, ff:size] = Af
            Amat[ff:size] += -np.outer(Bf, fw_row)
        return Amat, b

    def configurations(self) -> list[tuple[bool, bool]]:
        """Contact configurations this plant can be in."""
        dampers = (False, True) if self.has_damper else (False,)
        waves = (False, True) if self.wave_contact else (False,)
        return [(w, d) for w in waves for d in dampers]


def _radii(thetas: FloatArray) -> FloatArray:
    """For each direction theta, the largest r with |R(r e^{i theta})| <= 1 + tol for every
    smaller r (the DP5 stability region along that ray), to ~1e-9 by bisection."""
    grid = np.linspace(0.0, 8.0, 801)[1:]
    z = grid[None, :] * np.exp(1j * thetas)[:, None]
    bad = np.abs(stability_function(z)) > 1.0 + _STAB_TOL
    first = np.where(bad.any(axis=1), bad.argmax(axis=1), grid.size)
    lo = np.where(first > 0, grid[np.maximum(first - 1, 0)], 0.0)
    hi = np.where(first < grid.size, grid[np.minimum(first, grid.size - 1)], 8.0)
    done = first >= grid.size
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        unstable = np.abs(stability_function(mid * np.exp(1j * thetas))) > 1.0 + _STAB_TOL
        hi = np.where(unstable & ~done, mid, hi)
        lo = np.where(~unstable & ~done, mid, lo)
    return np.where(done, 8.0, lo)


def stability_limit(params: PlantParams) -> float:
    """Largest fixed DP5 step, s, for which every eigenvalue h*lambda of every contact
    configuration's A lies in the DP5 stability region."""
    return fastest_dynamics(params)[0]


def fastest_dynamics(params: PlantParams) -> tuple[float, float]:
    """(DP5 stability bound h_max [s], largest |Im lambda| [rad/s]) over every contact
    configuration's A: the step the fastest decay allows, and the fastest oscillation
    (the highest mode kept, or a contact) the step must resolve."""
    probe = params
    if isinstance(params.F_w, str):  # 'measured' does not change A
        import dataclasses

        probe = dataclasses.replace(params, F_w=None)
    plant = Plant(probe)
    h_max = math.inf
    omega_max = 0.0
    for wave, damper in plant.configurations():
        Amat, _ = plant.affine(wave, damper, switch_closed=False)
        lams = np.linalg.eigvals(Amat)
        # Rigid-body modes give (numerically split) zero eigenvalues: skip those tiny
        # against the fastest dynamics; they never limit the step.
        mags = np.abs(lams)
        keep = mags > 1e-6 * float(np.max(mags))
        if keep.any():
            radii = _radii(np.angle(lams[keep]))
            h_max = min(h_max, float(np.min(radii / mags[keep])))
            omega_max = max(omega_max, float(np.max(np.abs(lams[keep].imag))))
    return h_max, omega_max


register_dynamics(fastest_dynamics)  # the parameters' step checks (dt bound, dt: auto)
