"""Parity: the same runs through the CLI's JSON and through Python give
identical numbers (exact equality: both sides call the same library
functions on the same doubles; only wall-clock times differ)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import fmscope

from conftest import run_cli


def cli_json(cli: Path, *args: str) -> Any:
    r = run_cli(cli, *args, "--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def without_times(x: Any) -> Any:
    """Drop the fit's wall time (`seconds`), which no two runs share."""
    if isinstance(x, dict):
        return {k: without_times(v) for k, v in x.items() if k != "seconds"}
    if isinstance(x, list):
        return [without_times(v) for v in x]
    return x


def test_val_cli_simulate_gives_the_same_log(tmp_path: Path, cli: Path) -> None:
    out = tmp_path / "cli.parquet"
    r = run_cli(
        cli, "simulate", "--test", "chirp 1 20 1 2", "--seed", "5",
        "--set", "load.inertia_kg_m2=1.7", "--effect", "valve_stiction", "--out", str(out),
    )
    assert r.returncode == 0, r.stderr
    m = fmscope.Model.default().set("load.inertia_kg_m2", 1.7).effect_on("valve_stiction")
    ours = fmscope.simulate(m, "chirp 1 20 1 2", seed=5)
    theirs = fmscope.read_log(out)
    assert ours.frame.equals(theirs.frame)
    assert ours.meta == theirs.meta


def test_val_cli_model_default_prints_the_same_file(cli: Path) -> None:
    r = run_cli(cli, "model", "--default", "--effects", "orifice_nonlinearity", "--free")
    assert r.returncode == 0, r.stderr
    assert fmscope.Model.default(free=True).to_toml() == r.stdout


def test_val_cli_metrics_json(cli: Path, logs: dict[str, Path]) -> None:
    paths = [str(p) for p in logs.values()]
    theirs = cli_json(cli, "metrics", *paths, "--epsilon", "0.1", "--margin", "0.07")
    ours = fmscope.metrics(paths, epsilon=0.1, margin=0.07)
    assert [t["report"] for t in theirs] == [o.to_dict() for o in ours]


def test_val_cli_validate_json(cli: Path, logs: dict[str, Path]) -> None:
    paths = [str(p) for p in logs.values()]
    m = fmscope.Model.default().set("valve.rated_flow_lpm", 30.0)
    mp = Path(paths[0]).parent / "shifted.toml"
    m.save(mp)
    theirs = cli_json(cli, "validate", "--model", str(mp), *paths)
    assert fmscope.validate(fmscope.Model.load(mp), paths).to_dict() == theirs
    # And the text report is the CLI's, line for line.
    r = run_cli(cli, "validate", "--model", str(mp), *paths)
    assert fmscope.validate(m, paths).text == r.stdout


def test_val_cli_fit_json(cli: Path, logs: dict[str, Path], tmp_path: Path) -> None:
    paths = [str(p) for p in logs.values()]
    start = fmscope.Model.default(free=True).set("valve.rated_flow_lpm", 30.0)
    mp = tmp_path / "start.toml"
    start.save(mp)
    out = tmp_path / "fitted.toml"
    theirs = cli_json(cli, "fit", "--model", str(mp), *paths, "--out", str(out))
    ours = fmscope.fit(fmscope.Model.load(mp), paths, progress=False)
    assert without_times(ours.to_dict()) == without_times(theirs)
    # The fitted model is the file the CLI wrote.
    assert ours.model == fmscope.Model.load(out)


def test_val_cli_diagnose_json(cli: Path, logs: dict[str, Path], tmp_path: Path) -> None:
    paths = [str(p) for p in logs.values()]
    m = fmscope.Model.default(effects=[])  # the orifice law left out of the model
    mp = tmp_path / "lacks_orifice.toml"
    m.save(mp)
    args = ["--candidate", "orifice_nonlinearity", "--candidate", "valve_null_bias"]
    theirs = cli_json(cli, "diagnose", "--model", str(mp), *paths[:2],
                      "--held-out", paths[2], *args)
    ours = fmscope.diagnose(
        m, paths[:2], held_out=[paths[2]],
        candidates=["orifice_nonlinearity", "valve_null_bias"], progress=False,
    )
    assert ours.to_dict() == theirs
