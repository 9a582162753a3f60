"""The exceptions of fmscope: one class per kind of error.

Each carries the message the CLI prints after ``error:`` (every context,
outermost first, e.g. ``reading run.csv: run.csv: axis `inner` has no
required signal `pos` (signals found: t, demand_pos)``) and, as attributes,
what the message names: ``file``, ``axis``, ``signal``, ``path`` (a model
parameter's dotted path) or ``url``; ``None`` where the error names none.

    FmscopeError
    ├── LogError                  reading or writing a log
    │   ├── LogFileError          the file cannot be opened or read (also an OSError)
    │   ├── UnsupportedFormatError  not .mcap, .parquet or .csv
    │   ├── MissingSignalError    a required signal (t, demand_pos, pos) is absent
    │   ├── AxisError             the axis asked for is absent, or one must be named
    │   ├── CorruptLogError       bad magic, truncated, malformed, no complete sample
    │   ├── BadSampleError        a non-finite value, time not increasing, lengths differ
    │   ├── LogWriteError         the log cannot be written
    │   └── FrameError            a Python table that is not a table of numbers
    ├── ModelError                a model file or model change
    │   ├── ModelFileError        the model file cannot be read (also an OSError)
    │   ├── ModelParseError       not a model file (TOML syntax, unknown key)
    │   ├── ParameterError        a parameter out of range, or a path that is not one
    │   ├── UnknownNameError      an effect, structure or subsystem name not in the catalogue
    │   ├── TestProcedureError    a test procedure that does not parse
    │   └── SimulationError       the simulation diverged, or its input is unusable
    ├── AnalysisError             the numerics
    │   ├── SignalError           a signal empty, too short, non-uniformly sampled
    │   ├── FitError              nothing to fit, or a fit that failed
    │   ├── UnusableRunsError     no run has what the check needs
    │   └── OptionError           an option out of its range (also a ValueError)
    ├── TrendError                runs that cannot be put on one time line
    └── ViewerError               a rerun recording
        └── NoViewerError         no viewer listens at the URL (also a ConnectionError)
"""

from __future__ import annotations


class FmscopeError(Exception):
    """Every error fmscope raises."""

    file: str | None
    axis: str | None
    signal: str | None
    path: str | None
    url: str | None

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        axis: str | None = None,
        signal: str | None = None,
        path: str | None = None,
        url: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.axis = axis
        self.signal = signal
        self.path = path
        self.url = url

    def __str__(self) -> str:
        return self.message


class FmscopeOSError(FmscopeError, OSError):
    """An operating-system error fmscope met outside a log or model file."""


class LogError(FmscopeError):
    """Reading or writing a log."""


class LogFileError(LogError, OSError):
    """The log file cannot be opened or read."""


class UnsupportedFormatError(LogError):
    """The file is not .mcap, .parquet or .csv."""


class MissingSignalError(LogError):
    """A required signal (t, demand_pos, pos) is not in the log."""


class AxisError(LogError):
    """The axis asked for is not in the file, or the file holds several."""


class CorruptLogError(LogError):
    """The file is damaged: bad magic, truncated, malformed records."""


class BadSampleError(LogError):
    """A sample breaks the log's rules (finite values, increasing time)."""


class LogWriteError(LogError):
    """The log cannot be written."""


class FrameError(LogError):
    """A Python table that cannot be read as a log's columns."""


class ModelError(FmscopeError):
    """A model file, or a change to a model."""


class ModelFileError(ModelError, OSError):
    """The model file cannot be read."""


class ModelParseError(ModelError):
    """The text is not a model file."""


class ParameterError(ModelError):
    """A parameter out of its range, or a dotted path that names none."""


class UnknownNameError(ModelError):
    """A name (effect, structure) not in the catalogue, or one listed twice."""


class TestProcedureError(ModelError):
    """A test procedure that does not parse."""

    __test__ = False  # not a pytest test class


class SimulationError(ModelError):
    """The simulation diverged, or its input is unusable."""


class AnalysisError(FmscopeError):
    """The numerics refused the data."""


class SignalError(AnalysisError):
    """A signal empty, too short, non-finite or non-uniformly sampled."""


class FitError(AnalysisError):
    """Nothing to fit, or a fit that failed."""


class UnusableRunsError(AnalysisError):
    """No run has the signals a check needs."""


class OptionError(AnalysisError, ValueError):
    """An option out of its range."""


class TrendError(FmscopeError):
    """Runs that cannot be put on one time line."""


class ViewerError(FmscopeError):
    """Writing or sending a rerun recording."""


class NoViewerError(ViewerError, ConnectionError):
    """No rerun viewer listens at the URL."""


class FmscopeWarning(UserWarning):
    """Part of the input dropped or left missing, an effect not fitted:
    what the CLI prints as ``warning:``."""


__all__ = [n for n in dir() if n.endswith(("Error", "Warning"))]
