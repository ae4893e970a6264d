"""What a controller is: the per-axis law (:class:`Controller`) and its kind (:class:`ControllerKind`).

A controller kind is one module (``hil/control/kinds/<name>.py``, or a plug-in's) holding its
rig-file tables, how it is built from them, its linear blocks for the loop model, whether it is
linear, its design space (the knobs ``hil design --tune / --band / --calibrate`` search) and its
thesis reference; one entry point under ``hil.controllers`` (or
:meth:`hil.config.registry.Registry.register` on :data:`hil.config.controllers.CONTROLLERS`)
registers it. The loop, the loop model, the design report and the tuner ask the kind; none of
them names a controller. :class:`ControllerKindBase` gives the defaults a kind overrides.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from hil.config.controllers import CONTROLLERS, ControllerTable

if TYPE_CHECKING:
    import control
    import numpy as np

    from hil.config.rigfile import RigFile
    from hil.control.design_space import DesignSpace


@runtime_checkable
class Controller(Protocol):
    """One axis's control law: fused estimates in, torque (N m) out (:mod:`hil.control.laws`).

    ``mode`` is 0 on its own law, 1 on the standard fallback with the array invalid, 2 when a
    friction-compensated law runs the standard because the bearing is not driven.
    """

    @property
    def mode(self) -> int: ...

    @property
    def torque(self) -> float: ...

    def step(
        self,
        rate: float,
        accel: float,
        accel_valid: bool = True,
        rate_ref: float = 0.0,
        rel_angle: float = 0.0,
    ) -> float: ...

    def reset(self) -> None:
        """Back to the state it was built in (integrators, filters and delay lines at zero)."""
        ...

    def state(self) -> tuple[float, ...]:
        """Its internal states, in a fixed order (for inspection and tests)."""
        ...


@runtime_checkable
class ControllerKind(Protocol):
    """A registered controller kind (see the module docstring)."""

    name: str
    rank: int  # the order listings show (the thesis's four first); plug-ins: 100
    summary: str  # one line for the CLI's help
    reference: str  # the thesis section and equations it implements, or "beyond the thesis"
    tables: tuple[ControllerTable, ...]
    requires: tuple[str, ...]
    linear: bool  # False: the loop model's margins hold for its linear part only
    space: DesignSpace | None  # its design variables; None: it has none of its own
    space_of: str | None  # the kind whose design space sets its gains (None: not designable)
    rows: tuple[str, ...]  # the controllers whose margins one design of it sets
    fallback_tuned: bool  # its fallback's gains are its own design's (the tuner checks them)

    def build(self, spec: RigFile, axis: str, dt: float) -> Controller: ...

    def blocks(self, spec: RigFile, axis: str, gains: Any = None) -> control.StateSpace: ...

    def open_loop(
        self, spec: RigFile, axis: str, freq_hz: np.ndarray, E: np.ndarray, gains: Any = None
    ) -> np.ndarray | None: ...

    def fallback_gains(self, spec: RigFile, axis: str) -> Any: ...

    def report_gains(self, ctl: Any) -> dict: ...

    def zero_damping(self, spec: RigFile, axis: str) -> float | None: ...


class ControllerKindBase:
    """Defaults for a controller kind: designed from ``[controllers.standard]`` and its own
    tables, linear, no design space, the loop broken at the torque command, falling back to the
    standard gains, no design rule of its own."""

    name: str = ""
    rank: int = 100
    summary: str = ""
    reference: str = "beyond the thesis"
    tables: tuple[ControllerTable, ...] = ()
    requires: tuple[str, ...] = ("standard",)
    linear: bool = True
    space: DesignSpace | None = None
    fallback_tuned: bool = False

    @property
    def space_of(self) -> str | None:
        return self.name if self.space is not None else None

    @property
    def rows(self) -> tuple[str, ...]:
        return (self.name,)

    def build(self, spec: RigFile, axis: str, dt: float) -> Controller:
        raise NotImplementedError(f"controller kind {self.name!r} defines no build()")

    def blocks(self, spec: RigFile, axis: str, gains: Any = None) -> control.StateSpace:
        raise NotImplementedError(f"controller kind {self.name!r} defines no blocks()")

    def open_loop(
        self, spec: RigFile, axis: str, freq_hz: np.ndarray, E: np.ndarray, gains: Any = None
    ) -> np.ndarray | None:
        """The open loop where the thesis breaks it, if not at the torque command (None)."""
        return None

    def fallback_gains(self, spec: RigFile, axis: str) -> Any:
        """The PII2 gains it falls back with (None: it is the standard law itself)."""
        return getattr(spec.controllers.standard, axis)

    def report_gains(self, ctl: Any) -> dict:
        """The gains ``hil design`` reports of a built controller."""
        return {}

    def zero_damping(self, spec: RigFile, axis: str) -> float | None:
        """Damping of the PII2 zero pair its design sets (the design rule's floor), or None."""
        return None

    def compiled(self, ctl: Any):
        """The compiled form of a controller this kind built (:class:`hil.control.kernels.
        CompiledLaw`), for the batched virtual-time runs; None: it runs tick by tick. The
        default knows every law of :mod:`hil.control.laws`."""
        from hil.control.kernels import pack

        return pack(ctl)


KIND_MEMBERS = (
    "name", "rank", "summary", "reference", "tables", "requires", "linear", "space", "space_of",
    "rows", "fallback_tuned", "build", "blocks", "open_loop", "fallback_gains", "report_gains",
    "zero_damping",
)  # fmt: skip
"""What :class:`ControllerKind` asks of a kind (named in the error for one that lacks some)."""


def _not_a_kind(kind: object) -> str | None:
    if not isinstance(kind, ControllerKind):
        missing = [n for n in KIND_MEMBERS if not hasattr(kind, n)]
        return f"not a controller kind (missing: {', '.join(missing)})"
    return None


def controller_kind(name: str) -> ControllerKind:
    """The registered kind ``name`` (:class:`hil.config.registry.UnknownKind` naming the
    others; :class:`hil.config.registry.PluginError` when it is not a :class:`ControllerKind`)."""
    from hil.config.registry import PluginError

    kind = CONTROLLERS.get(name)
    why = _not_a_kind(kind)
    if why:
        raise PluginError(f"controller {name!r}: {why}")
    return kind  # type: ignore[return-value]


def controller_kinds() -> list[ControllerKind]:
    """Every registered kind, in :attr:`ControllerKind.rank` order."""
    return [controller_kind(n) for n in CONTROLLERS.names()]


def pii2_gains(ctl: Any, prefix: str = "") -> dict:
    """kp, ki, kv of a PII2 law (``prefix`` before each key)."""
    return {f"{prefix}{k}": float(getattr(ctl, k)) for k in ("kp", "ki", "kv")}
