"""fmscope from Python: the same logs, models and analyses as the
``fmscope`` command line, with polars frames.

    import fmscope
    log = fmscope.read_log("run.mcap")             # a Log: .frame (polars), .meta, .warnings
    model = fmscope.Model.load("axis.toml")        # or fmscope.Model.default()
    v = fmscope.validate(model, ["run.mcap"])      # where the model fails
    v.subsystems                                   # a polars DataFrame

Every function calls the library functions the matching CLI subcommand
calls, with the same defaults, so the numbers are those of
``fmscope <command> --json`` (``.to_dict()`` gives that JSON). Errors are
the classes of :mod:`fmscope.errors`, with the CLI's messages. Long calls
release the GIL and report progress (``progress=``: ``True`` prints to
stderr, ``False`` is quiet, a callable gets ``(stage, done, total, message)``).
"""

from __future__ import annotations

import json
import os
import sys
import warnings as _warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Union, cast

import polars as pl

from . import _fmscope as _native
from .errors import *  # noqa: F401,F403 (the exception classes are part of the API)
from .errors import FmscopeWarning, OptionError

Model = _native.Model
__version__: str = _native.__version__
EFFECTS: tuple[str, ...]
STRUCTURES: tuple[str, ...]
_e, _s = _native.catalogue()
EFFECTS, STRUCTURES = tuple(_e), tuple(_s)
del _e, _s

PathLike = Union[str, "os.PathLike[str]"]
Progress = Union[bool, Callable[[str, int, int, str], Any], None]


class Log:
    """One axis of a log: its columns as a polars DataFrame (``t`` first,
    SI-with-units names such as ``pos``, ``dp``, ``demand_pos``), the run
    metadata, and the warnings of reading it (parts dropped or left
    missing, by file, column and rows)."""

    frame: pl.DataFrame
    axis: str
    meta: dict[str, str]
    warnings: list[str]
    sources: list[dict[str, Any]]
    name: str

    def __init__(
        self,
        frame: pl.DataFrame,
        axis: str = "inner",
        meta: Mapping[str, str] | None = None,
        warnings: Sequence[str] = (),
        sources: Sequence[Mapping[str, Any]] = (),
        name: str = "frame",
    ) -> None:
        self.frame = frame
        self.axis = axis
        self.meta = dict(meta or {})
        self.warnings = list(warnings)
        self.sources = [dict(s) for s in sources]
        self.name = name

    @property
    def test(self) -> str:
        """The ``test`` metadata (the procedure that made the run)."""
        return self.meta.get("test", "")

    def __len__(self) -> int:
        return self.frame.height

    def __getitem__(self, column: str) -> pl.Series:
        return self.frame[column]

    def __repr__(self) -> str:
        return (
            f"Log({self.name!r}, axis {self.axis!r}, {self.frame.height} rows, "
            f"columns {self.frame.columns}, {len(self.warnings)} warning(s))"
        )


LogLike = Union[PathLike, Log, pl.DataFrame]


def _frame(table: Any) -> pl.DataFrame:
    return pl.DataFrame(table)


def _warn(messages: Iterable[str]) -> None:
    for m in messages:
        _warnings.warn(m, FmscopeWarning, stacklevel=3)


def _progress(progress: Progress) -> Callable[[str, int, int, str], None] | None:
    if progress is True:
        return _print_progress
    if progress is False or progress is None:
        return None
    if callable(progress):
        return progress
    raise OptionError(f"progress={progress!r}: expected True, False or a callable")


_last_stage: list[str] = [""]


def _print_progress(stage: str, done: int, total: int, message: str) -> None:
    """The CLI's progress bar, as a line that rewrites itself on stderr."""
    width = 30
    filled = width if total == 0 else min(width, width * done // max(total, 1))
    bar = "=" * filled + " " * (width - filled)
    end = "\n" if done >= total else ""
    sys.stderr.write(f"\r{stage:>12} [{bar}] {done}/{total} {message}\x1b[K{end}")
    sys.stderr.flush()


def _logs_arg(logs: LogLike | Iterable[LogLike]) -> list[Any]:
    """Paths as ``os.fspath``; frames as ``(name, test, frame)``."""
    if isinstance(logs, (str, os.PathLike, Log, pl.DataFrame)):
        logs = [logs]
    out: list[Any] = []
    for i, item in enumerate(logs):
        if isinstance(item, Log):
            out.append((item.name, item.test, item.frame, dict(item.meta)))
        elif isinstance(item, pl.DataFrame):
            out.append((f"frame{i}", "", item))
        elif isinstance(item, (str, os.PathLike)):
            out.append(os.fspath(item))
        else:
            out.append(item)  # the native side names what it got
    return out


def read_log(path: PathLike, axis: str | None = None) -> Log:
    """Read one axis of a log (.mcap, .parquet, .csv), as ``fmscope
    inspect`` reads it. ``axis`` names one in a file holding several.

    Raises :class:`LogFileError` (missing or unreadable file),
    :class:`MissingSignalError` (``.signal`` names it), :class:`AxisError`,
    :class:`CorruptLogError`, :class:`UnsupportedFormatError`."""
    table, ax, meta, warnings, sources = _native.read_log(os.fspath(path), axis)
    log = Log(_frame(table), ax, meta, warnings, sources, name=os.fspath(path))
    _warn(warnings)
    return log


def write_log(
    log: Log | pl.DataFrame,
    path: PathLike,
    meta: Mapping[str, str] | None = None,
    axis: str | None = None,
) -> None:
    """Write a log (.mcap, .parquet or .csv by the extension), checked as
    ``RunLog::from_columns`` checks it: ``t``, ``demand_pos`` and ``pos``
    present, every value finite, ``t`` strictly increasing. ``meta`` and
    ``axis`` default to those of a :class:`Log`."""
    if isinstance(log, Log):
        frame = log.frame
        m = dict(log.meta)
        m.update(meta or {})
        ax = axis or log.axis
    else:
        frame, m, ax = log, dict(meta or {}), axis or "inner"
    _native.write_log(frame, os.fspath(path), ax, {str(k): str(v) for k, v in m.items()})


def simulate(
    model: Model,
    test: str,
    seed: int | None = None,
    duration: float | None = None,
    name: str | None = None,
    progress: Progress = False,
) -> Log:
    """Run a test procedure on the simulated axis (``fmscope simulate``):
    ``step AMP_DEG``, ``sine FREQ_HZ AMP_DEG``, ``chirp F0 F1 AMP DURATION``,
    ``multisine F0 F1 AMP DURATION``, ``peak-rate``, ``inner-stiction FREQ
    AMP_V``, ``replay FILE``. ``seed`` sets the sensor noise's seed
    (``--seed``); ``duration`` [s] overrides the test's own. Returns the log
    the CLI would write, as a :class:`Log`."""
    table, meta = _native.simulate(model, test, seed, duration, _progress(progress))
    label = name or f"{model.name}:{test}" + (f":seed{seed}" if seed is not None else "")
    return Log(_frame(table), meta.get("axis", "inner"), meta, name=label)


class Metrics:
    """The seed's performance measures of one run (``fmscope metrics``):
    steps, frequency response, peak rate and acceleration, sizing and
    specification checks, stiction."""

    def __init__(self, log: str, report: dict[str, Any], text: str) -> None:
        self.log = log
        self.report = report
        self.text = text

    def to_dict(self) -> dict[str, Any]:
        """The report as ``fmscope metrics --json`` prints it."""
        return self.report

    def value(self, key: str) -> Any:
        """A measure's value, or ``None`` when it is unavailable (then
        ``unavailable(key)`` says why)."""
        v = self.report.get(key)
        if isinstance(v, dict) and v.get("status") == "unavailable":
            return None
        return v

    def unavailable(self, key: str) -> str | None:
        """Why a measure is missing, or ``None`` when it is there."""
        v = self.report.get(key)
        if isinstance(v, dict) and v.get("status") == "unavailable":
            return v.get("reason")
        return None

    @property
    def steps(self) -> pl.DataFrame:
        """One row per step: its metrics and pass/fail (empty when none)."""
        rows = self.value("steps")
        return pl.DataFrame(rows) if rows else pl.DataFrame()

    @property
    def frequency_response(self) -> pl.DataFrame:
        """The closed-loop frequency response's points (empty when none)."""
        v = self.value("frequency_response")
        pts = v.get("points") if isinstance(v, dict) else None
        return pl.DataFrame(pts) if pts else pl.DataFrame()

    def __getitem__(self, key: str) -> Any:
        return self.report[key]

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"Metrics({self.log!r})"


def metrics(
    logs: LogLike | Iterable[LogLike],
    axis: str | None = None,
    uut_rate: float | None = None,
    uut_acc: float | None = None,
    epsilon: float | None = None,
    margin: float | None = None,
) -> Metrics | list[Metrics]:
    """The seed's measures of each log (``fmscope metrics --json``); one
    :class:`Metrics` for one log, a list for several. ``uut_rate`` [deg/s]
    with ``uut_acc`` [deg/s²] check the sizing (seed 4.1); ``epsilon`` with
    ``margin`` the Fig. 24 specification."""
    single = isinstance(logs, (str, os.PathLike, Log, pl.DataFrame))
    reports, warnings = _native.metrics(_logs_arg(logs), axis, uut_rate, uut_acc, epsilon, margin)
    _warn(warnings)
    out = [Metrics(name, json.loads(j), text) for name, j, text in reports]
    return out[0] if single else out


class Validation:
    """``fmscope validate``: each subsystem driven by its measured inputs
    and compared with its measured output: the fit, the residual tests and
    the regimes where the model fails."""

    def __init__(self, report: dict[str, Any], text: str) -> None:
        self.report = report
        self.text = text

    def to_dict(self) -> dict[str, Any]:
        """The report as ``fmscope validate --json`` prints it."""
        return self.report

    @property
    def subsystems(self) -> pl.DataFrame:
        """One row per subsystem: fit [%], residual RMS and max, the worst regime."""
        rows = []
        for s in self.report["subsystems"]:
            fit = s["fit_pct"]
            worst = s["worst_regimes"][0] if s["worst_regimes"] else None
            rows.append(
                {
                    "subsystem": s["name"],
                    "signal": s["signal"],
                    "fit_pct": fit.get("value") if isinstance(fit, dict) else fit,
                    "rms": s["rms"],
                    "max_abs": s["max_abs"],
                    "runs": len(s["runs"]),
                    "skipped": len(s["skipped"]),
                    "held_out": s["held_out"],
                    "worst_regime": worst["regime"] if worst else None,
                    "worst_excess_share": worst["excess_share"] if worst else None,
                }
            )
        return pl.DataFrame(rows)

    @property
    def regimes(self) -> pl.DataFrame:
        """One row per subsystem and regime: residual energy share, time
        share, the share its time in each run explains (expected_share) and
        the excess over it, largest first within a subsystem."""
        rows = [
            {
                "subsystem": s["name"],
                "regime": r["regime"],
                "energy_share": r["energy_share"],
                "time_share": r["time_share"],
                "expected_share": r["expected_share"],
                "excess_share": r["excess_share"],
                "intervals": len(r["intervals"]),
            }
            for s in self.report["subsystems"]
            for r in s["worst_regimes"]
        ]
        return pl.DataFrame(rows)

    @property
    def intervals(self) -> pl.DataFrame:
        """Where each subsystem's residual left its band: run, regime, start, end [s]."""
        rows = [
            {
                "subsystem": s["name"],
                "regime": r["regime"],
                "run": i["run"],
                "t_start_s": i["t_start_s"],
                "t_end_s": i["t_end_s"],
            }
            for s in self.report["subsystems"]
            for r in s["worst_regimes"]
            for i in r["intervals"]
        ]
        schema = {"subsystem": pl.String, "regime": pl.String, "run": pl.String,
                  "t_start_s": pl.Float64, "t_end_s": pl.Float64}
        return pl.DataFrame(rows, schema=schema)

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return "Validation(\n" + repr(self.subsystems) + "\n)"


def validate(
    model: Model,
    logs: LogLike | Iterable[LogLike],
    subsystems: Sequence[str] | None = None,
    axis: str | None = None,
) -> Validation:
    """Compare the model with logs subsystem by subsystem (``fmscope
    validate --json``). ``subsystems``: compensator, valve, load, loop
    (default all four). Raises :class:`UnusableRunsError` when no
    subsystem can be checked on the logs, naming the missing signals."""
    j, text, warnings = _native.validate(model, _logs_arg(logs), list(subsystems or []), axis)
    _warn(warnings)
    return Validation(json.loads(j), text)


def predict(
    model: Model, log: LogLike, subsystem: str, axis: str | None = None
) -> pl.DataFrame:
    """A subsystem driven by the run's measured inputs, as ``validate``
    and ``view`` compute it (the valve and load restarted from the
    measurement every 50 ms): ``t``, then per output ``<signal>``
    (measured), ``<signal>_model`` and ``<signal>_residual`` (measured −
    model, the viewer's sign). Outputs: compensator ``dp_demand``/``drive``, valve ``dp``,
    load ``rate``, loop ``pos`` and ``dp``."""
    return _frame(_native.predict(model, _logs_arg(log)[0], subsystem, axis))


class Fit:
    """``fmscope fit``: the fitted model and, per subsystem, the cost
    before and after and each parameter's estimate."""

    def __init__(self, model: Model, results: list[dict[str, Any]], notes: list[str]) -> None:
        self.model = model
        self.results = results
        self.notes = notes

    def to_dict(self) -> list[dict[str, Any]]:
        """The results as ``fmscope fit --json`` prints them."""
        return self.results

    @property
    def params(self) -> pl.DataFrame:
        """One row per fitted parameter: subsystem, path, start, value, 1σ, bounds,
        the bound it ends at (``lower``, ``upper`` or null) and its 95 % interval
        (one-sided, to the bound, when it ends at one)."""
        rows = [
            {"subsystem": r["subsystem"], "at_bound": None, **p}
            for r in self.results for p in r["params"]
        ]
        schema: dict[str, pl.DataType | type[pl.DataType]] = {
            "subsystem": pl.String, "path": pl.String, "start": pl.Float64,
            "value": pl.Float64, "std_error": pl.Float64, "min": pl.Float64,
            "max": pl.Float64, "at_bound": pl.String, "interval_95": pl.List(pl.Float64)}
        return pl.DataFrame(rows, schema=schema)

    @property
    def costs(self) -> pl.DataFrame:
        """One row per subsystem: cost before and after, iterations, converged."""
        return pl.DataFrame(
            [
                {k: r[k] for k in ("subsystem", "cost_start", "cost_end", "iterations",
                                   "converged", "seconds")}
                | {"runs": len(r["runs"])}
                for r in self.results
            ]
        )

    @property
    def warnings(self) -> list[str]:
        return [w for r in self.results for w in r["warnings"]]

    def __repr__(self) -> str:
        return f"Fit({self.model!r},\n{self.params!r})"


def fit(
    model: Model,
    logs: LogLike | Iterable[LogLike],
    subsystems: Sequence[str] | None = None,
    add: Sequence[str] | None = None,
    max_iterations: int = 30,
    axis: str | None = None,
    progress: Progress = True,
) -> Fit:
    """Fit the model's free parameters to logs subsystem by subsystem
    (``fmscope fit --json``): compensator, valve, load by default, each
    from its own measured inputs; ``add`` switches effects on and fits them
    too (``--add``). The model passed in is left unchanged; the result's
    ``.model`` is the fitted one (``fit.fitted_on`` names the runs used)."""
    fitted, j, notes, warnings = _native.fit(
        model, _logs_arg(logs), list(subsystems or []), list(add or []), max_iterations,
        axis, _progress(progress),
    )
    res = Fit(fitted, json.loads(j), notes)
    _warn(notes + res.warnings + warnings)
    return res


class Diagnosis:
    """``fmscope diagnose``: each effect of the catalogue added, refitted on
    the fit runs and scored on the held-out ones; the verdict and the
    ranking, best first. ``.model`` is the model with the first-ranked
    counting effect added and refitted (``None`` when none counts)."""

    def __init__(self, report: dict[str, Any], how: str, model: Model | None) -> None:
        self.report = report
        self.how = how
        self.model = model

    def to_dict(self) -> dict[str, Any]:
        """The diagnosis as ``fmscope diagnose --json`` prints it."""
        return self.report

    @property
    def verdict(self) -> str:
        """``missing_effect``, ``unsupported_effect``, ``adequate`` or ``undecided``."""
        return str(self.report["verdict"])

    @property
    def reason(self) -> str:
        return str(self.report["reason"])

    @property
    def _last(self) -> dict[str, Any]:
        its = self.report.get("iterations")
        return its[-1] if its else self.report

    @property
    def best(self) -> str | None:
        """The first-ranked effect when it counts, else ``None``."""
        d = self.report["iterations"][0] if "iterations" in self.report else self.report
        r = d["ranking"]
        if d["verdict"] == "missing_effect" and r and r[0]["significant"]:
            return str(r[0]["effect"])
        return None

    @property
    def added(self) -> list[str]:
        """Effects added by an iterated diagnosis (``iterate=True``)."""
        return list(self.report.get("added", []))

    @property
    def removed(self) -> list[str]:
        """Effects an iterated diagnosis removed as not supported by the data."""
        return list(self.report.get("removed", []))

    @property
    def subsystems(self) -> pl.DataFrame:
        """One row per subsystem of the baseline (of the last round when
        iterated): held-out error beyond the noise (null: not scored), RMS
        over the noise's RMS, within the bar, why it is not scored."""
        schema = {"subsystem": pl.String, "error": pl.Float64, "over_noise": pl.Float64,
                  "within": pl.Boolean, "unscored": pl.String}
        rows = [{k: s.get(k) for k in schema} for s in self._last.get("subsystems", [])]
        return pl.DataFrame(rows, schema=schema)

    @property
    def questioned(self) -> pl.DataFrame:
        """One row per effect the model has, tried removed (of the last round
        when iterated): held-out error with and without it, whether the data
        support it, whether its removal counts, whether the data can judge it
        (not while its subsystem fails with it in)."""
        schema = {"effect": pl.String, "subsystem": pl.String, "error_with": pl.Float64,
                  "error_without": pl.Float64, "supported": pl.Boolean,
                  "removal_counts": pl.Boolean, "judged": pl.Boolean}
        rows = [{k: q.get(k) for k in schema} for q in self._last.get("questioned", [])]
        return pl.DataFrame(rows, schema=schema)

    @property
    def ranking(self) -> pl.DataFrame:
        """One row per candidate (of the first round when iterated): held-out
        error before and after, reduction [%], whether it counts, the regime
        its improvement sits in, BIC before and after."""
        d = self.report["iterations"][0] if "iterations" in self.report else self.report
        rows = [
            {
                "effect": r["effect"],
                "subsystem": r["subsystem"],
                "error_before": r["error_before"],
                "error_after": r["error_after"],
                "reduction_pct": r["reduction_pct"],
                "significant": r["significant"],
                "regime": r["evidence"]["regime"],
                "regime_removed_pct": r["evidence"]["regime_removed_pct"],
                "bic_before": r["evidence"]["bic_before"],
                "bic_after": r["evidence"]["bic_after"],
            }
            for r in d["ranking"]
        ]
        schema = {"effect": pl.String, "subsystem": pl.String, "error_before": pl.Float64,
                  "error_after": pl.Float64, "reduction_pct": pl.Float64,
                  "significant": pl.Boolean, "regime": pl.String,
                  "regime_removed_pct": pl.Float64, "bic_before": pl.Float64,
                  "bic_after": pl.Float64}
        return pl.DataFrame(rows, schema=schema)

    @property
    def params(self) -> pl.DataFrame:
        """The first-ranked candidate's fitted parameters."""
        d = self.report["iterations"][0] if "iterations" in self.report else self.report
        if not d["ranking"]:
            return pl.DataFrame()
        return pl.DataFrame(d["ranking"][0]["params"])

    def __repr__(self) -> str:
        return f"Diagnosis({self.verdict}: {self.reason}\n{self.ranking!r})"


def diagnose(
    model: Model,
    logs: LogLike | Iterable[LogLike],
    held_out: LogLike | Iterable[LogLike] | None = None,
    candidates: Sequence[str] | None = None,
    iterate: bool = False,
    max_rounds: int = 4,
    max_iterations: int = 30,
    min_reduction_pct: float = 20.0,
    axis: str | None = None,
    save: PathLike | None = None,
    progress: Progress = True,
    keep_every_run: bool = False,
    min_margin_pct: float = 5.0,
    max_adequate_error: float = 0.05,
) -> Diagnosis:
    """Which effect of the catalogue is the model missing (``fmscope
    diagnose --json``)? Each candidate is added, refitted on ``logs`` and
    scored on ``held_out`` (default: the split the CLI makes: the runs the
    model names in ``fit.fitted_on`` are fitted on, else every second log
    is held out). ``iterate`` adds the first-ranked counting effect and
    diagnoses again (two or more effects missing). ``save`` also records
    the diagnosis for rerun (``--save``). When a subsystem fails with
    every candidate and one fitting run outweighs all the others in its
    baseline fit, the diagnosis is made again without that run
    (``left_out`` in the result); ``keep_every_run`` never leaves one out
    (``--keep-every-run``). The thresholds are the CLI's:
    ``min_reduction_pct`` (an effect counts when it cuts its subsystem's
    held-out error by this much), ``min_margin_pct`` (by how many
    %-points the first counting effect must beat the next of its
    subsystem, else ``undecided``) and ``max_adequate_error`` (the
    held-out error beyond the noise above which a subsystem fails); a
    value out of range raises ``OptionError``."""
    h = None if held_out is None else _logs_arg(held_out)
    j, how, warnings, m = _native.diagnose(
        model, _logs_arg(logs), h, list(candidates or []), iterate, max_rounds,
        max_iterations, min_reduction_pct, axis,
        None if save is None else os.fspath(save), _progress(progress),
        keep_every_run, min_margin_pct, max_adequate_error,
    )
    _warn(warnings)
    return Diagnosis(json.loads(j), how, m)


class Trend:
    """The valve's stiction over months of runs of one table and axis
    (``fmscope_analysis::trend``): each run's estimate in fractions of the
    spool span with its interval and source (or why it cannot tell), the
    robust (Theil–Sen) line, change points, an alert and a forecast of when
    it will cross the threshold."""

    def __init__(self, report: dict[str, Any]) -> None:
        self.report = report

    def to_dict(self) -> dict[str, Any]:
        """The trend as JSON (issue 14's shape)."""
        return self.report

    @property
    def runs(self) -> pl.DataFrame:
        """One row per run in ``started_at`` order: estimate, lo, hi,
        source, used, and the reason when it is not used."""
        cols = ["run", "started_at", "test", "estimate", "lo", "hi", "source", "used", "reason",
                "reversals", "dither_amp_v", "stuck_time_pct"]
        schema = {"run": pl.String, "started_at": pl.String, "test": pl.String,
                  "estimate": pl.Float64, "lo": pl.Float64, "hi": pl.Float64,
                  "source": pl.String, "used": pl.Boolean, "reason": pl.String,
                  "reversals": pl.Int64, "dither_amp_v": pl.Float64,
                  "stuck_time_pct": pl.Float64}
        rows = [{k: r.get(k) for k in cols} for r in self.report["runs"]]
        return pl.DataFrame(rows, schema=schema).with_columns(
            pl.col("started_at").str.to_datetime(time_zone="UTC", strict=False).alias("date")
        )

    @property
    def fit(self) -> dict[str, Any] | None:
        return cast("dict[str, Any] | None", self.report["fit"])

    @property
    def alert(self) -> dict[str, Any] | None:
        return cast("dict[str, Any] | None", self.report["alert"])

    @property
    def forecast(self) -> dict[str, Any] | None:
        return cast("dict[str, Any] | None", self.report["forecast"])

    @property
    def change_points(self) -> pl.DataFrame:
        return pl.DataFrame(self.report["change_points"])

    @property
    def threshold(self) -> float:
        return float(self.report["threshold"])

    def __repr__(self) -> str:
        used = sum(r["used"] for r in self.report["runs"])
        return (f"Trend({self.report['table']}/{self.report['axis']}: {used} of "
                f"{len(self.report['runs'])} runs used, alert {self.alert and self.alert['kind']}, "
                f"forecast {self.forecast and self.forecast['crossing_date']})")


def trend(
    logs: LogLike | Iterable[LogLike],
    model: Model | None = None,
    threshold: float | None = None,
    table: str | None = None,
    axis: str | None = None,
    progress: Progress = False,
) -> Trend:
    """The valve's stiction across the runs of one table and axis, ordered
    by their ``started_at``: each run's estimate on the reference ``model``
    (default: the documented default axis; ``valve_stiction`` is added if
    it lacks it), the trend, change points, an alert when it crosses
    ``threshold`` (default 0.02 of the spool span) or its growth jumps, and
    a forecast of the crossing. A run that cannot tell (no ``drive``, too
    few reversals) is listed with the reason and left out of the fit."""
    m = model if model is not None else Model.default()
    j, warnings = _native.trend(m, _logs_arg(logs), threshold, table, axis, _progress(progress))
    _warn(warnings)
    return Trend(json.loads(j))


def _models_arg(models: Model | Sequence[Model] | Mapping[str, Model]) -> list[Model]:
    if isinstance(models, Model):
        return [models]
    if isinstance(models, Mapping):
        out = []
        for label, m in models.items():
            c = m.copy()
            c.name = str(label)
            out.append(c)
        return out
    return list(models)


def to_rrd(
    logs: LogLike | Iterable[LogLike],
    path: PathLike,
    models: Model | Sequence[Model] | Mapping[str, Model] = (),
    subsystems: Sequence[str] | None = None,
    epsilon: float | None = None,
    margin: float | None = None,
    open_on: str | None = None,
    axis: str | None = None,
) -> Path:
    """Write the runs as a rerun recording (``fmscope view --save``): the
    measured signals, each model simulated subsystem by subsystem over the
    measurement, residuals, where each model fails, the seed's measures.
    ``models`` side by side (a dict gives their labels). Open the file with
    ``rerun PATH``. Returns the path."""
    w = _native.record(
        _logs_arg(logs), _models_arg(models), save=os.fspath(path),
        subsystems=list(subsystems or []), epsilon=epsilon, margin=margin,
        open_on=open_on, axis=axis,
    )
    _warn(w)
    return Path(path)


def view(
    logs: LogLike | Iterable[LogLike],
    models: Model | Sequence[Model] | Mapping[str, Model] = (),
    url: str | None = None,
    spawn: bool = False,
    subsystems: Sequence[str] | None = None,
    epsilon: float | None = None,
    margin: float | None = None,
    open_on: str | None = None,
    axis: str | None = None,
) -> None:
    """Send the recording of :func:`to_rrd` to a running rerun viewer
    (``fmscope view --connect URL``; default ``rerun+http://127.0.0.1:9876/proxy``)
    or start one (``spawn=True``). Raises :class:`NoViewerError` at once
    when nothing listens at the URL."""
    if not spawn and url is None:
        url = "rerun+http://127.0.0.1:9876/proxy"
    w = _native.record(
        _logs_arg(logs), _models_arg(models), connect=None if spawn else url, spawn=spawn,
        subsystems=list(subsystems or []), epsilon=epsilon, margin=margin,
        open_on=open_on, axis=axis,
    )
    _warn(w)


__all__ = [
    "EFFECTS", "STRUCTURES", "Diagnosis", "Fit", "Log", "Metrics", "Model", "Trend", "Validation",
    "diagnose", "fit", "metrics", "predict", "read_log", "simulate", "to_rrd", "trend", "validate", "view",
    "write_log",
] + [n for n in dir() if n.endswith(("Error", "Warning"))]
