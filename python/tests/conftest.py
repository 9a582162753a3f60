"""Shared fixtures: logs simulated once per session, and the CLI binary
the parity tests compare with (built by `cargo test --workspace` or
`cargo build -p fmscope-cli` into the target dir)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

import fmscope

REPO = Path(__file__).resolve().parents[2]


def _cli() -> Path:
    if "FMSCOPE_BIN" in os.environ:
        return Path(os.environ["FMSCOPE_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "debug" / "fmscope"


@pytest.fixture(scope="session")
def cli() -> Path:
    """The `fmscope` binary of this checkout."""
    path = _cli()
    if not path.exists():
        pytest.fail(
            f"{path} not found: build it with `cargo build -p fmscope-cli` "
            "(or set FMSCOPE_BIN); the parity tests compare with it"
        )
    return path


def run_cli(cli: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(cli), *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.fixture(scope="session")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A small test set of the default axis written by the Python binding:
    two steps and a sine (MCAP, Parquet, CSV), each with its own noise seed."""
    d = tmp_path_factory.mktemp("logs")
    model = fmscope.Model.default()
    out = {}
    for name, test, seed, ext in [
        ("step", "step 1", 1, "mcap"),
        ("sine", "sine 2 1", 2, "parquet"),
        ("step5", "step 5", 3, "csv"),
    ]:
        p = d / f"{name}.{ext}"
        fmscope.write_log(fmscope.simulate(model, test, seed=seed, duration=1.0), p)
        out[name] = p
    return out
