"""Type stubs of the native module (Rust, pyo3). Use the wrappers in
:mod:`fmscope`; these return the CLI's JSON as text and tables as
:class:`ArrowTable` (an Arrow C stream)."""

from collections.abc import Callable, Sequence
from typing import Any, Self, final

__all__ = [
    "Model",
    "ArrowTable",
    "read_log",
    "write_log",
    "simulate",
    "metrics",
    "validate",
    "fit",
    "diagnose",
    "record",
    "predict",
    "trend",
    "catalogue",
    "__version__",
]

__version__: str

_Progress = Callable[[str, int, int, str], object] | None
_Logs = Sequence[str | tuple[str, str, Any] | tuple[str, str, Any, dict[str, str]]]

@final
class ArrowTable:
    """A table to hand to an Arrow consumer (``polars.DataFrame(t)``,
    ``pyarrow.table(t)``): the log's columns, shared, not copied."""

    def __arrow_c_stream__(self, requested_schema: object | None = None) -> object: ...
    def __len__(self) -> int: ...

@final
class Model:
    """A simulated axis: controller, valve, actuator, load, sensors, the
    effects on and the free parameters of a fit. Changing methods change
    the model in place and return it; ``copy()`` keeps the original."""

    name: str
    @staticmethod
    def load(path: str) -> Model:
        """The model file at ``path`` (``--model PATH``)."""
    @staticmethod
    def default(
        structure: str = "pressure_rate", effects: Sequence[str] | None = None, free: bool = False
    ) -> Model:
        """The documented default axis (``fmscope model --default``)."""
    @staticmethod
    def from_toml(text: str, name: str = "model") -> Model: ...
    def to_toml(self) -> str: ...
    def save(self, path: str) -> None: ...
    def get(self, path: str) -> float:
        """The number at a dotted parameter path."""
    def set(self, path: str, value: float | int | str | bool) -> Self:
        """``--set PATH=VALUE``."""
    @property
    def effects(self) -> list[str]: ...
    def effect_on(self, name: str, **params: float | str) -> Self:
        """``--effect NAME``, then its parameters."""
    def effect_off(self, name: str) -> Self: ...
    @property
    def free(self) -> list[dict[str, Any]]:
        """``[[fit.free]]``: dicts of path, min, max."""
    def set_free(self, path: str, min: float, max: float) -> Self: ...
    def unfree(self, path: str) -> Self: ...
    def free_datasheet(self) -> Self:
        """``fmscope model --default --free``."""
    @property
    def fitted_on(self) -> list[str]: ...
    def to_dict(self) -> dict[str, Any]: ...
    def copy(self) -> Model: ...
    def __copy__(self) -> Model: ...
    def __deepcopy__(self, memo: object) -> Model: ...
    def __eq__(self, value: object, /) -> bool: ...

def read_log(
    path: str, axis: str | None = None
) -> tuple[ArrowTable, str, dict[str, str], list[str], list[dict[str, Any]]]: ...
def write_log(table: Any, path: str, axis: str, meta: dict[str, str]) -> None: ...
def simulate(
    model: Model,
    test: str,
    seed: int | None = None,
    duration: float | None = None,
    progress: _Progress = None,
) -> tuple[ArrowTable, dict[str, str]]: ...
def metrics(
    logs: _Logs,
    axis: str | None = None,
    uut_rate: float | None = None,
    uut_acc: float | None = None,
    epsilon: float | None = None,
    margin: float | None = None,
) -> tuple[list[tuple[str, str, str]], list[str]]: ...
def validate(
    model: Model, logs: _Logs, subsystems: Sequence[str] = ..., axis: str | None = None
) -> tuple[str, str, list[str]]: ...
def fit(
    model: Model,
    logs: _Logs,
    subsystems: Sequence[str] = ...,
    add: Sequence[str] = ...,
    max_iterations: int = 30,
    axis: str | None = None,
    progress: _Progress = None,
) -> tuple[Model, str, list[str], list[str]]: ...
def diagnose(
    model: Model,
    logs: _Logs,
    held_out: _Logs | None = None,
    candidates: Sequence[str] = ...,
    iterate: bool = False,
    max_rounds: int = 4,
    max_iterations: int = 30,
    min_reduction_pct: float = 20.0,
    axis: str | None = None,
    save: str | None = None,
    progress: _Progress = None,
    keep_every_run: bool = False,
    min_margin_pct: float = 5.0,
    max_adequate_error: float = 0.05,
) -> tuple[str, str, list[str], Model | None]: ...
def record(
    logs: _Logs,
    models: Sequence[Model] = ...,
    save: str | None = None,
    connect: str | None = None,
    spawn: bool = False,
    subsystems: Sequence[str] = ...,
    epsilon: float | None = None,
    margin: float | None = None,
    open_on: str | None = None,
    axis: str | None = None,
) -> list[str]: ...
def predict(
    model: Model, log: str | tuple[str, str, Any], subsystem: str, axis: str | None = None
) -> ArrowTable: ...
def trend(
    model: Model,
    logs: _Logs,
    threshold: float | None = None,
    table: str | None = None,
    axis: str | None = None,
    progress: _Progress = None,
) -> tuple[str, list[str]]: ...
def catalogue() -> tuple[list[str], list[str]]: ...
