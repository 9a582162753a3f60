"""Execute every notebook of this folder top to bottom (nbclient, a fresh
kernel each, the folder as working directory), print each one's time, and
end with the plain `N passed, N failed` line. Exit status 1 if any failed.

    python3 notebooks/run.py [NOTEBOOK...]

Outputs are not written back: the notebooks stay stripped in git, and a
notebook that is not (a cell with outputs or an execution count, as a
saved Jupyter session leaves it) fails before it runs, named with its
cells. With FMSCOPE_NOTEBOOK_OUT=DIR the executed copies are saved there.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent


def unstripped(nb: nbformat.NotebookNode) -> list[int]:
    """The code cells (numbered from 0) that carry outputs or an execution
    count: what a notebook saved from a session holds and git should not."""
    return [
        i
        for i, c in enumerate(c for c in nb.cells if c.cell_type == "code")
        if c.get("outputs") or c.get("execution_count") is not None
    ]


def main() -> int:
    paths = [Path(p) for p in sys.argv[1:]] or sorted(HERE.glob("*.ipynb"))
    out_dir = os.environ.get("FMSCOPE_NOTEBOOK_OUT")
    passed = failed = 0
    for p in paths:
        nb = nbformat.read(p, as_version=4)
        dirty = unstripped(nb)
        if dirty:
            print(f"FAILED  {p.name}: code cells {dirty} carry outputs or execution counts; "
                  "clear them before committing (Jupyter: Edit > Clear All Outputs)", flush=True)
            failed += 1
            continue
        client = NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}
        )
        t0 = time.perf_counter()
        try:
            client.execute()
            ok = True
        except Exception:  # noqa: BLE001 (the cell's error is printed in full)
            ok = False
            traceback.print_exc()
        secs = time.perf_counter() - t0
        print(f"{'ok' if ok else 'FAILED':>6}  {secs:6.1f} s  {p.name}", flush=True)
        passed += ok
        failed += not ok
        if out_dir:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, Path(out_dir) / p.name)
    print(f"notebooks: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
