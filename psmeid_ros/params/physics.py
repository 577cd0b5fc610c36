"""Typed, validated physical parameters of the beam–wave–damper model.

All quantities are SI. Positions are metres along the hull measured from the hinge
(x = 0, pinned) toward the free tip (x = L). Vertical displacement is positive up.

The parameter set is one frozen dataclass, :class:`PlantParams`, whose fields and
defaults are the physics rows of :data:`psmeid_ros.params.table.TABLE`. It is built from a
mapping (a ROS 2 parameter file section, ``--set key=value`` overrides or ROS
parameters) by :meth:`PlantParams.from_mapping`, which rejects unknown keys, wrong
types, non-finite numbers and values outside their allowed range with a
:class:`~psmeid_ros.errors.ParameterError` naming key, value and range.

Derived quantities (beam mass, wave frequency and period, Eq. 16 pre-straining
stiffness, Eq. 19 initial deflection, half-sine force amplitude, release time,
sample arithmetic) live in one place: the properties of :class:`PlantParams`. The step
checks (the DP5 stability bound, ``dt: auto``) need the model's dynamics, which the model
registers (:func:`register_dynamics`): this module imports nothing of the model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.params.spec import coerce, did_you_mean
from psmeid_ros.params.table import PHYSICS_SPECS, default

__all__ = [
    "PlantParams",
    "auto_dt",
    "fastest_dynamics",
    "register_dynamics",
]


_Dynamics = Callable[["PlantParams"], tuple[float, float]]
_DYNAMICS: list[_Dynamics] = []


def register_dynamics(fn: _Dynamics) -> None:
    """Give the parameters the model's ``fastest_dynamics``: ``params -> (DP5 stability
    bound h_max [s], largest |Im lambda| [rad/s])``, over every contact configuration.

    The step checks need the model (the FEM beam and its contact configurations), and the
    model needs these parameters: the model registers the function when it is imported
    (psmeid_ros.model.plant), so this module imports nothing of it.
    """
    _DYNAMICS[:] = [fn]


def fastest_dynamics(params: PlantParams) -> tuple[float, float]:
    """The registered model's (h_max, |Im lambda|_max) of ``params``.

    Raises:
        RuntimeError: no model registered (import :mod:`psmeid_ros.model`).
    """
    if not _DYNAMICS:
        raise RuntimeError(
            "the step checks need the plant model: import psmeid_ros.model (it registers "
            "its fastest_dynamics) before validating a step"
        )
    return _DYNAMICS[0](params)


#: ``dt: auto`` keeps h*|Im lambda| of the fastest oscillation at or below this (DP5's
#: R(z) - e^z is about z^6/3600: 7e-8 per step, 2e-6 per cycle there) ...
AUTO_DT_OMEGA_H = 0.25
#: ... and the step at or below this fraction of the DP5 stability bound.
AUTO_DT_STABILITY_FRACTION = 0.5
#: ... and never above the paper's 1 us.
AUTO_DT_MAX = 1e-6


def auto_dt(params: PlantParams) -> float:
    """The ``dt: auto`` step, s: the largest sample_period / k (k whole) with
    h <= 1 us, h <= 0.5 h_stab and h |Im lambda|_max <= 0.25 over every contact
    configuration (the highest mode kept sets |Im lambda|_max once modes are added)."""
    h_stab, omega_max = fastest_dynamics(params)
    target = min(AUTO_DT_MAX, AUTO_DT_STABILITY_FRACTION * h_stab)
    if omega_max > 0.0:
        target = min(target, AUTO_DT_OMEGA_H / omega_max)
    period = 1.0 / params.sample_rate
    return float(f"{period / math.ceil(period / target * (1.0 - 1e-12)):.12g}")


def _with_auto_dt(params: PlantParams) -> PlantParams:
    try:
        probe = dataclasses.replace(params, dt=1.0 / params.sample_rate)
        return dataclasses.replace(params, dt=auto_dt(probe))
    except (ValueError, ArithmeticError):  # the cross-field checks of validate() say why
        return params


@dataclass(frozen=True)
class PlantParams:
    """Physical and numerical parameters of one simulation (SI units).

    Defaults are Table 1 of the paper with the corrections of docs/physics.md:
    ``m_d`` from ``damper_mass_ratio = 0.005``, ``k_ps``/``x_ps`` from Eqs. 16/19,
    ``k_d = c_d = c_w = 0``, ``zeta = 0``, wave and damper at L/2.
    ``None`` for ``m_d``, ``k_ps``, ``x_ps``, ``F_w``, ``x_w``, ``x_d`` means "derive".
    """

    rho: float = default("rho")
    E: float = default("E")
    L: float = default("L")
    width: float = default("width")
    thickness: float = default("thickness")
    m_d: float | None = default("m_d")
    damper_mass_ratio: float = default("damper_mass_ratio")
    m_c: float = default("m_c")
    m_w: float = default("m_w")
    k_cd: float = default("k_cd")
    c_cd: float = default("c_cd")
    k_cw: float = default("k_cw")
    c_cw: float = default("c_cw")
    k_w: float = default("k_w")
    c_w: float = default("c_w")
    k_d: float = default("k_d")
    c_d: float = default("c_d")
    k_ps: float | None = default("k_ps")
    x_ps: float | None = default("x_ps")
    F_w: float | str | None = default("F_w")
    omega0: float = default("omega0")
    g: float = default("g")
    gravity: str = default("gravity")
    zeta: float = default("zeta")
    rayleigh_alpha: float = default("rayleigh_alpha")
    rayleigh_beta: float = default("rayleigh_beta")
    rayleigh_form: str = default("rayleigh_form")
    n_modes: int = default("n_modes")
    n_elements: int = default("n_elements")
    x_w: float | None = default("x_w")
    x_d: float | None = default("x_d")
    wave_gap: float = default("wave_gap")
    release_delay_factor: float = default("release_delay_factor")
    dt: float = default("dt")
    t_end: float = default("t_end")
    sample_rate: float = default("sample_rate")
    peak_window: tuple[float, float] = default("peak_window")
    acc_bandwidth_hz: float = default("acc_bandwidth_hz")
    sensor_filter_order: int = default("sensor_filter_order")
    sensor_filter_hz: float = default("sensor_filter_hz")
    sensor_noise_force: float = default("sensor_noise_force")
    sensor_noise_acc: float = default("sensor_noise_acc")
    sensor_seed: int = default("sensor_seed")
    locate_contacts: bool = default("locate_contacts")
    damper: str = default("damper")
    damper_gravity: bool = default("damper_gravity")
    #: Where the values came from, for error messages (not a parameter).
    source: str | None = field(default=None, compare=False, repr=False)
    #: ``dt`` was given as ``auto``: it follows the model (:func:`auto_dt`) on every rebuild.
    dt_auto: bool = field(default=False, compare=False, repr=False)

    # ------------------------------------------------------------------ building
    @classmethod
    def from_mapping(
        cls,
        values: Mapping[str, Any],
        *,
        source: str | None = None,
        base: PlantParams | None = None,
        check_stability: bool = True,
    ) -> PlantParams:
        """Validate ``values`` and return a parameter set.

        Args:
            values: parameter names to raw values (YAML/ROS/``--set`` types).
            source: description of where the values came from, for messages.
            base: parameters to start from (defaults: Table 1).
            check_stability: also reject a step ``dt`` beyond the DP5 stability bound
                of the linearised model (needs the FEM; cheap).

        Raises:
            ParameterError: on the first bad key or value.
        """
        start = base if base is not None else cls()
        changes: dict[str, Any] = {}
        for key, raw in values.items():
            if key not in PHYSICS_SPECS:
                raise ParameterError(
                    key,
                    raw,
                    "a known parameter name" + did_you_mean(str(key), PHYSICS_SPECS),
                    source,
                )
            changes[key] = coerce(key, raw, PHYSICS_SPECS[key], source)
        # m_d and damper_mass_ratio replace each other.
        if "m_d" in changes and "damper_mass_ratio" in changes:
            if changes["m_d"] is not None:
                raise ParameterError(
                    "m_d",
                    values["m_d"],
                    "either m_d or damper_mass_ratio in one source, not both",
                    source,
                )
        elif "damper_mass_ratio" in changes:
            changes["m_d"] = None
        if "dt" in changes:
            changes["dt_auto"] = changes["dt"] is None
            if changes["dt"] is None:
                changes["dt"] = start.dt
        params = dataclasses.replace(start, source=source, **changes)
        if params.dt_auto:
            params = _with_auto_dt(params)
        nyquist = 0.5 * params.sample_rate
        if (
            "sample_rate" in changes
            and "acc_bandwidth_hz" not in changes
            and params.acc_bandwidth_hz >= nyquist
        ):
            raise ParameterError(
                "sample_rate",
                values["sample_rate"],
                f"a rate above 2 * acc_bandwidth_hz = {2 * params.acc_bandwidth_hz:g} Hz "
                "(or lower acc_bandwidth_hz too)",
                source,
            )
        params.validate(check_stability=check_stability)
        return params

    def with_overrides(self, values: Mapping[str, Any], source: str = "--set") -> PlantParams:
        """Return a copy with ``values`` applied and validated the same way."""
        return PlantParams.from_mapping(values, source=source, base=self)

    def validate(self, *, check_stability: bool = True) -> None:
        """Cross-field checks (positions on the beam, sample arithmetic, modes, step).

        Raises:
            ParameterError: naming the key, value and allowed range.
        """
        src = self.source
        for key in ("x_w", "x_d"):
            value = getattr(self, key)
            if value is not None and not (0.0 <= value <= self.L):
                raise ParameterError(key, value, f"a position in [0, L] = [0, {self.L:g}] m", src)
        dofs = 2 * self.n_elements + 1
        if self.n_modes > dofs:
            raise ParameterError(
                "n_modes",
                self.n_modes,
                f"an integer in [1, {dofs}] (the FEM's free DOFs for n_elements={self.n_elements})",
                src,
            )
        ratio = self.sample_period / self.dt
        # A rate so small that its period overflows (1/2.2e-311 = inf) is no whole multiple.
        if (
            not math.isfinite(ratio)
            or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio)
            or round(ratio) < 1
        ):
            raise ParameterError(
                "sample_rate",
                self.sample_rate,
                f"a rate whose period is a whole multiple of dt = {self.dt:g} s "
                f"(at most {1.0 / self.dt:g} Hz)",
                src,
            )
        if self.acc_bandwidth_hz >= 0.5 * self.sample_rate:
            raise ParameterError(
                "acc_bandwidth_hz",
                self.acc_bandwidth_hz,
                f"(0, {0.5 * self.sample_rate:g}) Hz: below the Nyquist frequency of "
                f"sample_rate = {self.sample_rate:g} Hz",
                src,
            )
        if self.t_end < self.sample_period:
            raise ParameterError(
                "t_end", self.t_end, f"at least one sample period ({self.sample_period:g} s)", src
            )
        if self.peak_window[0] > self.t_end:
            raise ParameterError(
                "peak_window",
                list(self.peak_window),
                f"[t0, t1] with 0 <= t0 < t1 and t0 <= t_end = {self.t_end:g} s (the window "
                "must hold samples of the run)",
                src,
            )
        if self.damper == "psmeid" and self.k_ps_eff <= 0:
            raise ParameterError("k_ps", self.k_ps, "a positive stiffness for psmeid", src)
        if self.damper != "none" and self.m_d_eff <= 0:
            raise ParameterError("m_d", self.m_d, "a positive mass", src)
        if check_stability:
            h_max = fastest_dynamics(self)[0]
            if self.dt > h_max:
                raise ParameterError(
                    "dt",
                    self.dt,
                    f"(0, {h_max:.4g}] s: the DP5 stability bound of this model "
                    "(largest |h*lambda| over its contact configurations)",
                    src,
                )

    def as_mapping(self) -> dict[str, Any]:
        """All parameters as plain values (what a parameter file would hold)."""
        out = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("source", "dt_auto")
        }
        out["peak_window"] = list(self.peak_window)
        if self.m_d is None:
            del out["m_d"]
        else:
            del out["damper_mass_ratio"]
        return out

    # ------------------------------------------------------------- derived values
    def modal_damping_ratios(self, omega: Sequence[float]) -> list[float]:
        """Damping ratio of each mode with natural frequency ``omega`` [rad/s].

        Elastic modes (omega > 0) get ``zeta + rayleigh_alpha/(2 omega) + rayleigh_beta
        omega/2`` (the modal form of C = alpha M + beta K plus a constant ratio); the rigid
        mode (omega = 0) stays undamped: a hull hinged to the boat keeps its rotation.
        """
        out = []
        for w in omega:
            if w > 0.0:
                out.append(
                    self.zeta + self.rayleigh_alpha / (2.0 * w) + self.rayleigh_beta * w / 2.0
                )
            else:
                out.append(0.0)
        return out

    def modal_damping_coefficients(self, omega: Sequence[float]) -> list[float]:
        """The modal damping coefficient c_i = 2 zeta_i omega_i of each mode, 1/s.

        ``rayleigh_form = 'elastic'``: the ratios of :meth:`modal_damping_ratios` (the rigid
        mode undamped). ``'standard'``: C = alpha M + beta K on every mode (mass-normalised
        modes: c_i = alpha + beta omega_i^2 + 2 zeta omega_i), so the rigid rotation gets
        c_0 = alpha: mass-proportional damping brakes it as a dashpot to ground would.
        """
        ratios = self.modal_damping_ratios(omega)
        out = [2.0 * z * w for z, w in zip(ratios, omega, strict=True)]
        if self.rayleigh_form == "standard":
            out = [c if w > 0.0 else self.rayleigh_alpha for c, w in zip(out, omega, strict=True)]
        return out

    @property
    def area(self) -> float:
        """Cross-section area b*h, m^2."""
        return self.width * self.thickness

    @property
    def EI(self) -> float:
        """Bending stiffness E*b*h^3/12, N m^2."""
        return self.E * self.width * self.thickness**3 / 12.0

    @property
    def m_beam(self) -> float:
        """Beam mass rho*b*h*L, kg."""
        return self.rho * self.area * self.L

    @property
    def m_d_eff(self) -> float:
        """Damper mass m_d, kg (explicit, or damper_mass_ratio * m_beam)."""
        return self.m_d if self.m_d is not None else self.damper_mass_ratio * self.m_beam

    @property
    def mass_ratio(self) -> float:
        """m_d / m_beam."""
        return self.m_d_eff / self.m_beam

    @property
    def omega_w(self) -> float:
        """Wave excitation frequency sqrt(k_cw/m_w), rad/s (Eq. 17)."""
        return math.sqrt(self.k_cw / self.m_w)

    @property
    def T_w(self) -> float:
        """Wave excitation period 2*pi/omega_w, s (Eq. 18)."""
        return 2.0 * math.pi / self.omega_w

    @property
    def x_w_eff(self) -> float:
        """Wave contact position, m from the hinge."""
        return self.L / 2.0 if self.x_w is None else self.x_w

    @property
    def x_d_eff(self) -> float:
        """Damper position, m from the hinge."""
        return self.L / 2.0 if self.x_d is None else self.x_d

    @property
    def v0(self) -> float:
        """Initial downward speed of the hull at the wave point, omega0*x_w, m/s."""
        return self.omega0 * self.x_w_eff

    @property
    def F_w_formula(self) -> float:
        """Half-sine force amplitude for a heavy hull, v0*sqrt(k_cw*m_w), N."""
        return self.v0 * math.sqrt(self.k_cw * self.m_w)

    @property
    def F_w_eff(self) -> float:
        """F_w used by Eq. 19, N. 'measured' must be resolved first (see simulate)."""
        if isinstance(self.F_w, str):
            raise ValueError("F_w='measured' must be resolved with resolve_measured_F_w()")
        return self.F_w_formula if self.F_w is None else float(self.F_w)

    @property
    def k_ps_eff(self) -> float:
        """Pre-straining spring stiffness, N/m: explicit, or 0.25*m_d*omega_w^2 (Eq. 16)."""
        return self.k_ps if self.k_ps is not None else 0.25 * self.m_d_eff * self.omega_w**2

    @property
    def x_ps_eff(self) -> float:
        """Initial spring deflection, m: explicit, or 0.63*F_w/k_ps (Eq. 19); 0 unless psmeid."""
        if self.damper != "psmeid":
            return 0.0
        return self.x_ps if self.x_ps is not None else 0.63 * self.F_w_eff / self.k_ps_eff

    @property
    def x_ps_design(self) -> float:
        """x_ps the PSMEID hardware would be cocked to (whatever the damper type), m."""
        return self.x_ps if self.x_ps is not None else 0.63 * self.F_w_eff / self.k_ps_eff

    @property
    def release_time(self) -> float:
        """Nominal release instant release_delay_factor*T_w after contact onset, s."""
        return self.release_delay_factor * self.T_w

    @property
    def release_step(self) -> int:
        """Integration step index at which the offline release happens (round to a step)."""
        return round(self.release_time / self.dt)

    @property
    def sample_period(self) -> float:
        """Sample period 1/sample_rate, s."""
        return 1.0 / self.sample_rate

    @property
    def steps_per_sample(self) -> int:
        """Whole DP5 steps per output sample."""
        return round(self.sample_period / self.dt)

    @property
    def n_samples(self) -> int:
        """Samples after t = 0 in [0, t_end] (the t = 0 sample is extra)."""
        return math.floor(self.t_end / self.sample_period + 1e-9)

    @property
    def release_delay_samples(self) -> int:
        """Trigger delay in whole samples, round(release_delay_factor*T_w / sample period)."""
        return round(self.release_time / self.sample_period)

    @property
    def sample_period_ns(self) -> int:
        """Sample period in integer nanoseconds (stamps are k * this)."""
        return round(self.sample_period * 1e9)
