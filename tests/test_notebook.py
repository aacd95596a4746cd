"""The example notebook runs top to bottom (executed with nbclient, as CI does)."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "first_hour.ipynb"


def test_first_hour_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:  # shipped without outputs: what runs here is what a reader runs
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None
    client = NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    try:
        client.execute()
    except Exception as exc:  # nbclient's CellExecutionError carries the cell's traceback
        pytest.fail(f"the notebook failed:\n{exc}")
    text = "\n".join(
        o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs
    )
    assert "rms image error over the last 20 %" in text
    assert "the plants differ by at most" in text
    assert (tmp_path / "first-hour.parquet").is_file()
    assert len(list((tmp_path / "first-hour-figures").glob("*.png"))) == 5
    images = [o for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert images, "the figure is displayed"
