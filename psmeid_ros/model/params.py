"""Typed, validated physical parameters of the beam–wave–damper model.

All quantities are SI. Positions are metres along the hull measured from the hinge
(x = 0, pinned) toward the free tip (x = L). Vertical displacement is positive up.

The parameter set is one frozen dataclass, :class:`PlantParams`. It is built from a
mapping (a ROS 2 parameter file section, ``--set key=value`` overrides or ROS
parameters) by :meth:`PlantParams.from_mapping`, which rejects unknown keys, wrong
types, non-finite numbers and values outside their allowed range with a
:class:`~psmeid_ros.errors.ParameterError` naming key, value and range.

Derived quantities (beam mass, wave frequency and period, Eq. 16 pre-straining
stiffness, Eq. 19 initial deflection, half-sine force amplitude, release time,
sample arithmetic) live in one place: the properties of :class:`PlantParams`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from psmeid_ros.errors import ParameterError
from psmeid_ros.interfaces.spec import ParamSpec, coerce

__all__ = [
    "DAMPER_TYPES",
    "PARAMETER_SPECS",
    "DamperType",
    "ParamSpec",
    "PlantParams",
    "auto_dt",
    "parse_set_overrides",
]

DamperType = Literal["none", "pmeid", "psmeid"]
DAMPER_TYPES: tuple[str, ...] = ("none", "pmeid", "psmeid")


#: Every physical/simulation parameter with its check. Order = documentation order.
PARAMETER_SPECS: dict[str, ParamSpec] = {
    "rho": ParamSpec("float", hi=1e6, unit="kg/m^3", doc="beam mass density", lo=0.0, lo_open=True),
    "E": ParamSpec("float", hi=1e13, unit="Pa", doc="beam elastic modulus", lo=0.0, lo_open=True),
    "L": ParamSpec(
        "float", hi=1e3, unit="m", doc="beam (hull) length, hinge to tip", lo=0.0, lo_open=True
    ),
    "width": ParamSpec("float", hi=1e2, unit="m", doc="beam width b", lo=0.0, lo_open=True),
    "thickness": ParamSpec("float", hi=1e2, unit="m", doc="beam thickness h", lo=0.0, lo_open=True),
    "m_d": ParamSpec(
        "float_or_auto",
        hi=1e6,
        unit="kg",
        doc="damper mass (auto: damper_mass_ratio * m_beam)",
        lo=0.0,
        lo_open=True,
    ),
    "damper_mass_ratio": ParamSpec(
        "float",
        hi=100.0,
        unit="",
        doc="m_d / m_beam, used when m_d is not given",
        lo=0.0,
        lo_open=True,
    ),
    "m_c": ParamSpec("float", hi=1e6, unit="kg", doc="damper contact mass", lo=0.0, lo_open=True),
    "m_w": ParamSpec("float", hi=1e6, unit="kg", doc="wave mass", lo=0.0, lo_open=True),
    "k_cd": ParamSpec(
        "float", hi=1e12, unit="N/m", doc="damper contact stiffness", lo=0.0, lo_open=True
    ),
    "c_cd": ParamSpec("float", hi=1e9, unit="N s/m", doc="damper contact damping", lo=0.0),
    "k_cw": ParamSpec(
        "float", hi=1e12, unit="N/m", doc="wave contact stiffness", lo=0.0, lo_open=True
    ),
    "c_cw": ParamSpec("float", hi=1e9, unit="N s/m", doc="wave contact damping", lo=0.0),
    "k_w": ParamSpec("float", hi=1e12, unit="N/m", doc="wave stiffness", lo=0.0),
    "c_w": ParamSpec("float", hi=1e9, unit="N s/m", doc="wave damping", lo=0.0),
    "k_d": ParamSpec("float", hi=1e12, unit="N/m", doc="damper-mass ground stiffness", lo=0.0),
    "c_d": ParamSpec("float", hi=1e9, unit="N s/m", doc="damper-mass ground damping", lo=0.0),
    "k_ps": ParamSpec(
        "float_or_auto",
        hi=1e12,
        unit="N/m",
        doc="pre-straining spring stiffness (auto: Eq. 16)",
        lo=0.0,
        lo_open=True,
    ),
    "x_ps": ParamSpec(
        "float_or_auto",
        hi=10.0,
        unit="m",
        doc="spring initial deflection (auto: Eq. 19)",
        lo=0.0,
    ),
    "F_w": ParamSpec(
        "float_or_auto",
        hi=1e9,
        unit="N",
        choices=("measured",),
        doc="excitation amplitude for Eq. 19 (auto: v0 sqrt(k_cw m_w); measured: no-damper peak)",
        lo=0.0,
        lo_open=True,
    ),
    "omega0": ParamSpec(
        "float", hi=1e3, unit="rad/s", doc="initial hull angular velocity", lo=0.0, lo_open=True
    ),
    "g": ParamSpec("float", hi=1e3, unit="m/s^2", doc="gravitational acceleration", lo=0.0),
    "zeta": ParamSpec(
        "float", hi=0.999, unit="", doc="modal damping ratio (elastic modes)", lo=0.0
    ),
    "rayleigh_alpha": ParamSpec(
        "float",
        lo=0.0,
        hi=1e6,
        unit="1/s",
        doc="mass-proportional Rayleigh damping: adds alpha/(2 w_i) to each elastic mode's zeta",
    ),
    "rayleigh_beta": ParamSpec(
        "float",
        lo=0.0,
        hi=1e-2,
        unit="s",
        doc="stiffness-proportional Rayleigh damping: adds beta w_i/2 to each elastic mode's zeta",
    ),
    "n_modes": ParamSpec("int", lo=1, hi=10_000, doc="modes kept (rigid + elastic)"),
    "n_elements": ParamSpec("int", lo=1, hi=2_000, doc="FEM beam elements"),
    "x_w": ParamSpec("float_or_auto", lo=0.0, unit="m", doc="wave contact position (auto: L/2)"),
    "wave_gap": ParamSpec(
        "float",
        lo=0.0,
        hi=100.0,
        unit="m",
        doc="initial hull-wave gap at x_w (0: contact at t = 0)",
    ),
    "x_d": ParamSpec("float_or_auto", lo=0.0, unit="m", doc="damper position (auto: L/2)"),
    "release_delay_factor": ParamSpec(
        "float", lo=0.0, hi=10.0, doc="switch release delay after contact onset, in T_w"
    ),
    "dt": ParamSpec(
        "float_or_auto",
        hi=1e-2,
        unit="s",
        doc="fixed DP5 integration step (auto: follows the fastest dynamics kept, see auto_dt)",
        lo=0.0,
        lo_open=True,
    ),
    "t_end": ParamSpec("float", hi=100.0, unit="s", doc="simulated time", lo=0.0, lo_open=True),
    "sample_rate": ParamSpec(
        "float", hi=1e9, unit="Hz", doc="sensor/output sample rate", lo=0.0, lo_open=True
    ),
    "peak_window": ParamSpec("window", unit="s", doc="[t0, t1] window for peak measures"),
    "acc_bandwidth_hz": ParamSpec(
        "float",
        lo=0.0,
        lo_open=True,
        hi=1e7,
        unit="Hz",
        doc="-3 dB corner of the accelerometer chain (4th-order Butterworth low-pass, causal)",
    ),
    "sensor_noise_force": ParamSpec(
        "float", lo=0.0, hi=1e6, unit="N", doc="sigma of white noise on the published wave_force"
    ),
    "sensor_noise_acc": ParamSpec(
        "float", lo=0.0, hi=1e6, unit="m/s^2", doc="sigma of white noise on tip_acceleration"
    ),
    "sensor_seed": ParamSpec("int", lo=0, hi=2**32 - 1, doc="seed of the sensor noise"),
    "locate_contacts": ParamSpec(
        "bool", doc="cut DP5 steps at located contact changes (more accurate; see performance.md)"
    ),
    "damper": ParamSpec("str", choices=DAMPER_TYPES, doc="damper type"),
    "damper_gravity": ParamSpec("bool", doc="also apply gravity to m_c and m_d"),
}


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
    from psmeid_ros.model.plant import fastest_dynamics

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


def _closest(key: str) -> str:
    near = difflib.get_close_matches(key, PARAMETER_SPECS, n=1)
    return f"; did you mean '{near[0]}'?" if near else ""


def parse_set_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Parse ``key=value`` strings (from ``--set``) into a mapping.

    Values are read as YAML scalars/lists (``1e-6``, ``true``, ``[0, 0.01]``, ``psmeid``).

    Raises:
        ParameterError: an item is not of the form ``key=value``.
    """
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(item, item, "the form key=value", "--set")
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except (yaml.YAMLError, ValueError, RecursionError):  # 5,000 digits, 2,000 deep
            value = text
        if isinstance(value, str):  # YAML 1.1 reads 1e-6 (no dot) as a string
            with contextlib.suppress(ValueError):
                number = float(value)
                if math.isfinite(number) or "inf" in value.lower():
                    value = number  # (not 5,000 digits read as inf)
        out[key] = value
    return out


@dataclass(frozen=True)
class PlantParams:
    """Physical and numerical parameters of one simulation (SI units).

    Defaults are Table 1 of the paper with the corrections of docs/physics.md:
    ``m_d`` from ``damper_mass_ratio = 0.005``, ``k_ps``/``x_ps`` from Eqs. 16/19,
    ``k_d = c_d = c_w = 0``, ``zeta = 0``, wave and damper at L/2.
    ``None`` for ``m_d``, ``k_ps``, ``x_ps``, ``F_w``, ``x_w``, ``x_d`` means "derive".
    """

    rho: float = 8400.0
    E: float = 120e9
    L: float = 0.6
    width: float = 0.06
    thickness: float = 0.008
    m_d: float | None = None
    damper_mass_ratio: float = 0.005
    m_c: float = 0.12e-3
    m_w: float = 0.1
    k_cd: float = 5e6
    c_cd: float = 80.0
    k_cw: float = 5e5
    c_cw: float = 0.0
    k_w: float = 2000.0
    c_w: float = 0.0
    k_d: float = 0.0
    c_d: float = 0.0
    k_ps: float | None = None
    x_ps: float | None = None
    F_w: float | str | None = None
    omega0: float = 1.0
    g: float = 9.81
    zeta: float = 0.0
    rayleigh_alpha: float = 0.0
    rayleigh_beta: float = 0.0
    n_modes: int = 5
    n_elements: int = 20
    x_w: float | None = None
    x_d: float | None = None
    wave_gap: float = 0.0
    release_delay_factor: float = 0.1
    dt: float = 1e-6
    t_end: float = 0.01
    sample_rate: float = 100e3
    peak_window: tuple[float, float] = (0.0, 0.01)
    acc_bandwidth_hz: float = 1000.0
    sensor_noise_force: float = 0.0
    sensor_noise_acc: float = 0.0
    sensor_seed: int = 0
    locate_contacts: bool = True
    damper: str = "psmeid"
    damper_gravity: bool = False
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
            if key not in PARAMETER_SPECS:
                raise ParameterError(
                    key, raw, "a known parameter name" + _closest(str(key)), source
                )
            changes[key] = coerce(key, raw, PARAMETER_SPECS[key], source)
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
            from psmeid_ros.model.plant import stability_limit

            h_max = stability_limit(self)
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
