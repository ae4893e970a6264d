"""The rig file's ``[controllers]`` tables, as the registered controller kinds declare them.

Each controller kind (one module under :mod:`hil.control.kinds`, or a plug-in's) declares the
tables it owns (:class:`ControllerTable`: name, pydantic model, required / default / optional)
and the tables it is designed from (``requires``). The rig file's ``[controllers]`` model is
built from the registry when a file is validated, so a registered kind's table is checked like
any other (unknown keys refused, ranges named) and nothing here names a controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, Literal, Protocol, runtime_checkable

from pydantic import AfterValidator, create_model

from hil.config.model import StrictModel
from hil.config.registry import CONTROLLER_GROUP, Registry

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


@dataclass(frozen=True)
class ControllerTable:
    """A ``[controllers.<name>]`` table a kind owns: ``required`` in every rig file, ``default``
    (the model's defaults when absent) or ``optional`` (None when absent)."""

    name: str
    model: type[StrictModel]
    presence: Literal["required", "default", "optional"] = "optional"


@runtime_checkable
class ControllerSchema(Protocol):
    """What the rig file asks of a controller kind (the rest: :mod:`hil.control.kind`)."""

    name: str
    rank: int
    tables: tuple[ControllerTable, ...]
    requires: tuple[str, ...]


def _not_a_schema(kind: object) -> str | None:
    if not isinstance(kind, ControllerSchema):
        return "not a controller kind (needs name, rank, tables, requires: hil.control.kind)"
    for t in kind.tables:
        if not (isinstance(t, ControllerTable) and t.name.isidentifier()):
            return f"table {t!r}: allowed a ControllerTable named like a TOML key (a_b)"
    return None


CONTROLLERS: Registry[ControllerSchema] = Registry(
    CONTROLLER_GROUP, "controller", _not_a_schema, rank=lambda k: k.rank
)
"""Every controller kind, by name (``standard``, ``accel-loop``, ...)."""


class ControllerTables(StrictModel):
    """The ``[controllers]`` tables; the fields are the registered kinds' (:func:`tables_model`)."""

    if TYPE_CHECKING:

        def __getattr__(self, name: str) -> Any: ...

    @classmethod
    def schema_model(cls) -> type[StrictModel]:
        """The model with the registered kinds' tables (for the error messages' allowed keys)."""
        return tables_model()


_MODELS: dict[int, type[ControllerTables]] = {}


def tables_model() -> type[ControllerTables]:
    """The ``[controllers]`` model of the registered kinds' tables (built once per registry
    state); two kinds owning one table name is an error naming both."""
    CONTROLLERS.names()  # loads the entry points (and sets the generation)
    key = CONTROLLERS.generation
    model = _MODELS.get(key)
    if model is None:
        fields: dict[str, Any] = {}
        owner: dict[str, str] = {}
        for name, kind in CONTROLLERS.items():
            for t in kind.tables:
                if t.name in owner:
                    raise ValueError(
                        f"[controllers.{t.name}] is declared by two controller kinds: "
                        f"{owner[t.name]!r} and {name!r}"
                    )
                owner[t.name] = name
                if t.presence == "required":
                    fields[t.name] = (t.model, ...)
                elif t.presence == "default":
                    fields[t.name] = (t.model, t.model())
                else:
                    fields[t.name] = (t.model | None, None)
        model = create_model(
            "ControllersSpec", __base__=ControllerTables, __module__=__name__, **fields
        )
        _MODELS.clear()
        _MODELS[key] = model
    return model


def __getattr__(name: str) -> Any:
    """``ControllersSpec``: the model of the registered kinds' tables, by that name, so that
    a rig file pickles by reference (a Dask worker builds the same model from its registry)."""
    if name not in _MODELS_BY_NAME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return _MODELS_BY_NAME[name]()


_MODELS_BY_NAME = {"ControllersSpec": tables_model}


def missing_table(spec: RigFile, name: str) -> str | None:
    """Why the rig file cannot build controller ``name`` - a table it is designed from is
    missing - or None. The one check of it (runs, campaigns, tuning, design)."""
    for table in CONTROLLERS.get(name).requires:
        if getattr(spec.controllers, table, None) is None:
            return f"controller {name!r} needs a [controllers.{table}] table"
    return None


def controller_names() -> tuple[str, ...]:
    """Every registered controller's name (the thesis's first, then the others)."""
    return CONTROLLERS.names()


def configured(spec: RigFile) -> list[str]:
    """The registered controllers this rig file has every table for."""
    return [n for n in controller_names() if missing_table(spec, n) is None]


def _registered(name: str) -> str:
    if name not in CONTROLLERS:
        raise ValueError(f"allowed {', '.join(controller_names())}")
    return name


ControllerName = Annotated[str, AfterValidator(_registered)]
"""A data file's controller field: a registered controller's name."""
