"""The binding's surface: logs in and out, models, simulate, metrics,
validate, fit, diagnose, recordings, progress and the GIL."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import polars as pl
import pyarrow as pa
import pytest

import fmscope


def test_inv_read_log_returns_the_written_frame_in_every_format(tmp_path: Path) -> None:
    # What simulate returns is what every format stores: the same values
    # bit for bit (MCAP and Parquet hold float64; the CSV writer prints the
    # shortest representation that parses back to the same double).
    run = fmscope.simulate(fmscope.Model.default(), "step 2", seed=7, duration=0.5)
    assert run.frame.columns[0] == "t"
    assert {"demand_pos", "pos", "dp", "drive"} <= set(run.frame.columns)
    assert run.frame.height == 2001  # 0.5 s at 4 kHz, both ends
    for ext in ("mcap", "parquet", "csv"):
        p = tmp_path / f"r.{ext}"
        fmscope.write_log(run, p)
        back = fmscope.read_log(p)
        assert back.frame.equals(run.frame), ext
        assert back.meta == run.meta and back.meta["test"].startswith("step 2")
        assert back.axis == "inner"
        assert back.warnings == []
        assert back.name == str(p)


def test_inv_the_arrow_stream_is_read_by_polars_and_pyarrow(logs: dict[str, Path]) -> None:
    table, *_ = fmscope._fmscope.read_log(str(logs["step"]))
    a = pa.table(table)
    b = pl.DataFrame(table)
    assert a.num_rows == b.height == len(table)
    assert a.column_names == b.columns
    assert a.column("pos").to_pylist() == b["pos"].to_list()
    # Every call of __arrow_c_stream__ is a fresh stream.
    assert pl.DataFrame(table).equals(b)


def test_inv_frames_and_paths_give_the_same_numbers(logs: dict[str, Path]) -> None:
    # A log handed over as a frame crosses back through the Arrow stream:
    # the analysis sees exactly the file's columns.
    m_path = fmscope.metrics(logs["step"])
    m_frame = fmscope.metrics(fmscope.read_log(logs["step"]))
    assert m_path.to_dict() == m_frame.to_dict()


def test_inv_model_set_get_effects_and_free(tmp_path: Path) -> None:
    m = fmscope.Model.default()
    assert m.effects == ["orifice_nonlinearity"]
    assert m.set("load.inertia_kg_m2", 2.5) is m  # in place, chainable
    assert m.get("load.inertia_kg_m2") == 2.5
    m.effect_on("valve_stiction", static_frac=0.02)
    assert m.effects == ["orifice_nonlinearity", "valve_stiction"]
    assert m.get("effects.valve_stiction.static_frac") == 0.02
    m.set("effects.valve_stiction.form", "two_parameter")
    m.set_free("effects.valve_stiction.static_frac", 0.0, 0.1)
    assert m.free == [{"path": "effects.valve_stiction.static_frac", "min": 0.0, "max": 0.1}]
    m.effect_off("valve_stiction")  # its free parameter goes with it
    assert m.effects == ["orifice_nonlinearity"] and m.free == []
    c = m.copy().set("sensors.seed", 9)
    assert c != m and m.get("sensors.seed") != 9
    p = tmp_path / "m.toml"
    m.save(p)
    assert fmscope.Model.load(p) == m
    assert fmscope.Model.load(p).name == "m"
    assert len(fmscope.Model.default(free=True).free) > 5
    assert fmscope.Model.default("displacement", effects=[]).effects == []
    assert m.to_dict()["load"]["inertia_kg_m2"] == 2.5


def test_inv_simulate_is_deterministic_and_the_seed_changes_the_noise() -> None:
    m = fmscope.Model.default()
    a = fmscope.simulate(m, "sine 1 1", seed=1, duration=0.25)
    b = fmscope.simulate(m, "sine 1 1", seed=1, duration=0.25)
    c = fmscope.simulate(m, "sine 1 1", seed=2, duration=0.25)
    assert a.frame.equals(b.frame)
    assert not a.frame["pos"].equals(c.frame["pos"])
    # The demand has no noise: the same whatever the seed.
    assert a.frame["demand_pos"].equals(c.frame["demand_pos"])


def test_inv_metrics_measures_a_step(logs: dict[str, Path]) -> None:
    m = fmscope.metrics(logs["step"])
    steps = m.steps
    assert steps.height == 1
    # The default axis settles a 1° step well inside the seed's 10 %
    # overshoot limit (README: rise 12.7 ms for pressure_rate).
    # README: rise 12.7 ms for pressure_rate on a 1° step.
    assert 0.005 < steps["rise_time_s"][0] < 0.05
    assert steps["overshoot_pass"][0]
    assert m.value("frequency_response") is None
    assert "no sine dwell or sweep" in m.unavailable("frequency_response")
    assert "rise" in str(m).lower()
    two = fmscope.metrics([logs["step"], logs["sine"]])
    assert [x.log for x in two] == [str(logs["step"]), str(logs["sine"])]


def test_inv_validate_the_true_model_fits(logs: dict[str, Path]) -> None:
    # The model that made the logs: the compensator is exact; the others
    # are noise-limited on these 1 s runs (measured: valve 79.5 %, load
    # 98.0 %, loop 84.6 %), so > 75 %; a model whose valve flows 40 % less
    # fits the valve worse.
    v = fmscope.validate(fmscope.Model.default(), list(logs.values()))
    subs = v.subsystems
    assert subs["subsystem"].to_list() == ["compensator", "valve", "load", "loop"]
    fit = dict(zip(subs["subsystem"], subs["fit_pct"]))
    assert fit["compensator"] > 99.9, fit
    assert min(fit.values()) > 75, fit
    flow = fmscope.Model.default().get("valve.rated_flow_lpm")
    off = fmscope.validate(fmscope.Model.default().set("valve.rated_flow_lpm", 0.6 * flow),
                           list(logs.values()), subsystems=["valve"])
    assert off.subsystems["fit_pct"][0] < fit["valve"] - 10, off.subsystems
    assert isinstance(v.regimes, pl.DataFrame)
    r = v.regimes
    # The excess is the energy share over the share each run's time explains.
    assert ((r["energy_share"] - r["expected_share"] - r["excess_share"]).abs() < 1e-12).all()
    assert "valve" in str(v)


def test_inv_predict_residual_is_measured_minus_model(logs: dict[str, Path]) -> None:
    # One sign everywhere, the viewer's: the residual is what the table did
    # that the model did not (measured − model), on a model off enough that
    # the residual is not noise alone.
    flow = fmscope.Model.default().get("valve.rated_flow_lpm")
    slow = fmscope.Model.default().set("valve.rated_flow_lpm", 0.6 * flow)
    p = fmscope.predict(slow, logs["step"], "valve")
    assert ((p["dp_residual"] - (p["dp"] - p["dp_model"])).abs() < 1e-12).all()
    assert p["dp_residual"].abs().max() > 1.0, p["dp_residual"].abs().max()


def test_inv_fit_recovers_a_shifted_inertia(logs: dict[str, Path]) -> None:
    # The inertia moved 30 % off and freed: the load fit brings it back to
    # within 2 % (README: J within 0.7 % on the standard test set; these
    # logs are 3 s in all).
    true_j = fmscope.Model.default().get("load.inertia_kg_m2")
    m = fmscope.Model.default().set("load.inertia_kg_m2", 1.3 * true_j)
    m.set_free("load.inertia_kg_m2", 0.5 * true_j, 2 * true_j)
    seen: list[tuple[str, int, int, str]] = []
    f = fmscope.fit(m, list(logs.values()), progress=lambda *a: seen.append(a))
    j = f.model.get("load.inertia_kg_m2")
    assert abs(j / true_j - 1) < 0.02, j
    assert m.get("load.inertia_kg_m2") == 1.3 * true_j  # the input is unchanged
    assert f.params["path"].to_list() == ["load.inertia_kg_m2"]
    assert f.model.fitted_on == [str(p) for p in logs.values()]
    assert seen and all(s[0] == "load" for s in seen)
    # Compensator and valve have nothing free: said, not silent.
    assert any("compensator: no free parameter" in n for n in f.notes)


def test_inv_long_calls_release_the_gil(logs: dict[str, Path]) -> None:
    # Proved by a condition, not by counting time slices: this thread runs
    # Python while the worker's innermost Python frame is fmscope.fit, i.e.
    # while the worker is inside the native call. The switch interval is
    # raised past the fit's length so the interpreter never takes the GIL
    # from a thread by itself; this thread can then only run while the
    # worker has given the GIL up, and fmscope.fit's own Python (argument
    # conversion, no I/O) gives it up nowhere but in the native call.
    flow = fmscope.Model.default().get("valve.rated_flow_lpm")
    m = fmscope.Model.default().set("valve.rated_flow_lpm", 1.2 * flow)
    m.set_free("valve.rated_flow_lpm", 0.5 * flow, 2 * flow)
    started = threading.Event()
    done = threading.Event()
    failed: list[BaseException] = []

    def work() -> None:
        try:
            started.set()
            fmscope.fit(m, list(logs.values()), subsystems=["valve"], progress=False)
        except BaseException as e:  # noqa: BLE001 (re-raised below)
            failed.append(e)
        finally:
            done.set()

    def in_native_fit(ident: int) -> bool:
        frame = sys._current_frames().get(ident)
        return (
            frame is not None
            and frame.f_code.co_name == "fit"
            and Path(frame.f_code.co_filename) == Path(fmscope.__file__)
        )

    seen_inside = False
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1000.0)
    try:
        th = threading.Thread(target=work)
        th.start()
        started.wait()
        while not done.is_set():
            assert th.ident is not None
            if in_native_fit(th.ident) and not done.is_set():
                seen_inside = True
            time.sleep(0.001)
        th.join()
    finally:
        sys.setswitchinterval(interval)
    assert not failed, failed
    assert seen_inside, "this thread never ran while the fit was inside the native call"


def test_inv_diagnose_gives_a_verdict_and_a_ranking(logs: dict[str, Path]) -> None:
    d = fmscope.diagnose(
        fmscope.Model.default(),
        [logs["step"], logs["sine"]],
        held_out=[logs["step5"]],
        candidates=["valve_null_bias", "internal_leakage"],
        progress=False,
        keep_every_run=True,
        max_adequate_error=1e-9,
    )
    assert d.verdict in {"missing_effect", "unsupported_effect", "undecided"}
    # The bar reaches the analysis: a subsystem is within it exactly when
    # its error is at most 1e-9 (the default bar, 0.05, would pass the
    # valve and load errors of a few thousandths these logs give).
    scored = [s for s in d.to_dict()["subsystems"] if s["error"] is not None]
    assert any(s["error"] > 1e-9 for s in scored), scored
    assert all(s["within"] == (s["error"] <= 1e-9) for s in scored), scored
    # Nothing is left out when asked not to (and two fitting runs are too
    # few for one to outweigh the others anyway).
    assert d.to_dict()["left_out"] is None
    skipped = {s["effect"] for s in d.to_dict()["skipped"]}
    assert set(d.ranking["effect"]) | skipped == {
        "valve_null_bias",
        "internal_leakage",
    } | (skipped & {"orifice_nonlinearity"})
    # The default model's one effect is tried removed; all four
    # subsystems are listed, in the fit's order.
    assert set(d.questioned["effect"]) | skipped >= {"orifice_nonlinearity"}
    assert d.subsystems["subsystem"].to_list() == ["compensator", "valve", "load", "loop"]
    assert d.to_dict()["held_out_runs"] == [str(logs["step5"])]


def test_inv_to_rrd_writes_a_recording_rerun_reads(tmp_path: Path, logs: dict[str, Path]) -> None:
    rerun = pytest.importorskip("rerun")
    out = fmscope.to_rrd(
        [logs["sine"]], tmp_path / "v.rrd", models={"true": fmscope.Model.default()},
        subsystems=["valve"],
    )
    assert out.stat().st_size > 10_000
    entities = set()
    for ch in rerun.experimental.RrdReader(str(out)).stream():
        entities.add(str(ch.entity_path))
    assert any("valve" in e for e in entities), sorted(entities)[:20]


def test_inv_progress_prints_to_stderr_by_default(
    logs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    m = fmscope.Model.default().set_free("load.inertia_kg_m2", 0.5, 5.0)
    fmscope.fit(m, [logs["sine"]])
    err = capsys.readouterr().err
    assert "load [" in err and "cost" in err


def test_inv_trend_orders_runs_and_reports_those_without_drive() -> None:
    # Four runs given out of date order, one without `drive`: the trend
    # lists them by started_at and leaves the drive-less one out, saying why.
    runs = []
    for k, day in enumerate([30, 0, 20, 10]):
        m = fmscope.Model.default().effect_on(
            "valve_stiction", static_frac=0.004 + 0.001 * day, coulomb_frac=0.002)
        m.set("run.started_at", f"2026-01-{1 + day:02d}T09:00:00Z").set("run.table", "t1")
        log = fmscope.simulate(m, "sine 1 0.25", seed=k, duration=4.0, name=f"day{day}")
        if day == 20:
            log = fmscope.Log(log.frame.drop("drive"), log.axis, log.meta, name=log.name)
        runs.append(log)
    tr = fmscope.trend(runs)
    r = tr.runs
    assert r["run"].to_list() == ["day0", "day10", "day20", "day30"]
    row = r.filter(pl.col("run") == "day20").row(0, named=True)
    assert not row["used"] and "drive" in row["reason"]
    assert tr.to_dict()["table"] == "t1"
    with pytest.raises(fmscope.TrendError, match="one table"):
        other = fmscope.simulate(fmscope.Model.default().set("run.table", "t2"), "step 1",
                                 duration=0.5, name="elsewhere")
        fmscope.trend([*runs, other])
