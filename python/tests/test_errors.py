"""Bad input: each kind of error its own class, with the CLI's message
(the text after `error: `) and the file, signal or parameter named."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest

import fmscope
from fmscope import errors

from conftest import run_cli


def cli_error(cli: Path, *args: str) -> str:
    r = run_cli(cli, *args)
    assert r.returncode == 2, r
    # The message may span lines (a TOML error quotes the file); it is
    # what follows the last `error: ` (warnings may come before it).
    at = r.stderr.rfind("error: ")
    assert at >= 0, r.stderr
    return r.stderr[at + len("error: "):].rstrip("\n")


def csv_without_pos(tmp_path: Path) -> Path:
    p = tmp_path / "nopos.csv"
    p.write_text("# test: step 1\nt,demand_pos,dp\n" + "".join(
        f"{i * 0.00025},{1.0 if i > 10 else 0.0},0.5\n" for i in range(40)
    ))
    return p


def test_val_cli_missing_file_is_a_log_file_error(tmp_path: Path, cli: Path) -> None:
    p = tmp_path / "absent.mcap"
    with pytest.raises(fmscope.LogFileError) as e:
        fmscope.read_log(p)
    assert isinstance(e.value, OSError) and isinstance(e.value, fmscope.LogError)
    assert e.value.file == str(p)
    assert str(e.value) == cli_error(cli, "metrics", str(p))


def test_val_cli_csv_without_pos_names_the_file_and_the_signal(tmp_path: Path, cli: Path) -> None:
    p = csv_without_pos(tmp_path)
    with pytest.raises(fmscope.MissingSignalError) as e:
        fmscope.metrics(p)
    assert e.value.signal == "pos"
    assert e.value.file == str(p)
    assert e.value.axis == "unnamed"  # a CSV without `# axis:` metadata
    assert "`pos`" in str(e.value) and str(p) in str(e.value)
    assert str(e.value) == cli_error(cli, "metrics", str(p))
    # The same from validate and read_log.
    with pytest.raises(fmscope.MissingSignalError):
        fmscope.validate(fmscope.Model.default(), [p])
    with pytest.raises(fmscope.MissingSignalError):
        fmscope.read_log(p)


def test_val_cli_bad_model_path_is_a_model_file_error(tmp_path: Path, cli: Path, logs) -> None:
    p = tmp_path / "nomodel.toml"
    with pytest.raises(fmscope.ModelFileError) as e:
        fmscope.Model.load(p)
    assert isinstance(e.value, OSError)
    assert e.value.file == str(p)
    assert str(e.value) == cli_error(cli, "validate", "--model", str(p), str(logs["step"]))


def test_val_cli_bad_model_text_is_a_parse_error(tmp_path: Path, cli: Path, logs) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[load]\ninertia = 'heavy'\n")
    with pytest.raises(fmscope.ModelParseError) as e:
        fmscope.Model.load(p)
    # The TOML message ends in a newline, which the CLI's eprintln doubles.
    assert str(e.value).rstrip("\n") == cli_error(cli, "validate", "--model", str(p), str(logs["step"]))
    assert str(p) in str(e.value)


def test_val_cli_a_bad_parameter_path_names_it(cli: Path, tmp_path: Path) -> None:
    with pytest.raises(fmscope.ParameterError) as e:
        fmscope.Model.default().set("load.mass_kg", 3.0)
    assert e.value.path == "load.mass_kg"
    expected = cli_error(
        cli, "simulate", "--set", "load.mass_kg=3.0", "--test", "step 1",
        "--out", str(tmp_path / "x.csv"),
    )
    # The CLI adds where the model came from.
    assert expected == f"in the default model: {e.value}"


def test_inv_out_of_range_and_unknown_names() -> None:
    with pytest.raises(fmscope.ParameterError) as e:
        fmscope.Model.default().set("load.inertia_kg_m2", -1.0)
    assert e.value.path == "load.inertia_kg_m2"
    with pytest.raises(fmscope.UnknownNameError, match="stickiness"):
        fmscope.Model.default().effect_on("stickiness")
    with pytest.raises(fmscope.UnknownNameError, match="valve_stiction"):
        fmscope.Model.default().effect_off("valve_stiction")
    with pytest.raises(fmscope.UnknownNameError, match="hexapod"):
        fmscope.Model.default("hexapod")
    with pytest.raises(fmscope.TestProcedureError, match="stepp"):
        fmscope.simulate(fmscope.Model.default(), "stepp 1")


def test_inv_fit_refuses_a_model_without_free_parameters(logs) -> None:
    with pytest.raises(fmscope.FitError, match=r"no parameter as free"):
        fmscope.fit(fmscope.Model.default(), [logs["step"]], progress=False)


def test_inv_validate_refuses_runs_no_subsystem_can_use(tmp_path: Path) -> None:
    # Only t, demand_pos, pos: nothing any subsystem but the loop is driven
    # by, and the loop subsystem left out.
    df = pl.DataFrame({"t": [i * 0.00025 for i in range(400)],
                       "demand_pos": [0.0] * 400, "pos": [0.0] * 400})
    with pytest.raises(fmscope.UnusableRunsError, match="drive"):
        fmscope.validate(fmscope.Model.default(), [df], subsystems=["valve", "load"])


def test_inv_bad_frames_name_the_column() -> None:
    df = pl.DataFrame({"t": [0.0, 1.0, 1.0], "demand_pos": [0.0] * 3, "pos": [0.0] * 3})
    with pytest.raises(fmscope.BadSampleError) as e:
        fmscope.metrics(df)
    assert e.value.signal == "t"
    df = pl.DataFrame({"t": [0.0, 1.0], "demand_pos": [0.0, float("nan")], "pos": [0.0, 0.0]})
    with pytest.raises(fmscope.BadSampleError) as e:
        fmscope.write_log(df, "never.csv")
    assert e.value.signal == "demand_pos"
    with pytest.raises(fmscope.FrameError, match="expected a table"):
        fmscope._fmscope.metrics([("x", "", 42)])
    with pytest.raises(fmscope.FrameError, match="not numeric"):
        fmscope.metrics(pl.DataFrame({"t": ["a"], "demand_pos": [0.0], "pos": [0.0]}))
    with pytest.raises(fmscope.UnsupportedFormatError):
        fmscope.write_log(
            pl.DataFrame({"t": [0.0, 1.0], "demand_pos": [0.0, 0.0], "pos": [0.0, 0.0]}),
            "x.txt",
        )


def test_inv_options_out_of_range(logs) -> None:
    with pytest.raises(fmscope.OptionError) as e:
        fmscope.diagnose(fmscope.Model.default(), [logs["step"]], min_reduction_pct=150)
    assert isinstance(e.value, ValueError)
    for bad, flag in [
        ({"min_margin_pct": 100.0}, "min-margin-pct"),
        ({"max_adequate_error": 0.0}, "max-adequate-error"),
        ({"max_iterations": 0}, "max-iterations"),
    ]:
        with pytest.raises(fmscope.OptionError, match=flag):
            fmscope.diagnose(fmscope.Model.default(), [logs["step"]], **bad)
    with pytest.raises(fmscope.OptionError, match="subsystem `pump`"):
        fmscope.validate(fmscope.Model.default(), [logs["step"]], subsystems=["pump"])


def test_inv_no_viewer_is_said_at_once(logs) -> None:
    with pytest.raises(fmscope.NoViewerError) as e:
        fmscope.view([logs["step"]], url="127.0.0.1:9")
    assert isinstance(e.value, ConnectionError)
    assert "127.0.0.1:9" in str(e.value)


def test_inv_every_error_class_is_an_fmscope_error() -> None:
    names = [n for n in errors.__all__ if n.endswith("Error")]
    assert len(names) >= 20
    for n in names:
        assert issubclass(getattr(errors, n), fmscope.FmscopeError), n
