"""`pr-sim reproduce` writes every figure, recording and a complete report."""
from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import pytest

FIGURES = ("fig7-nyquist.png", "fig8-turn.png", "fig9-turn.png", "fig12-bump.png")


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    root = Path(__file__).resolve().parent.parent
    p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "reproduce", "--out", str(out), "--progress"], cwd=root,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "running" in p.stderr  # the progress display
    return out


def test_every_figure_is_a_sensible_png(reproduced: Path) -> None:
    for name in FIGURES:
        w, h = _png_size(reproduced / name)
        assert w >= 600 and h >= 400, (name, w, h)


def test_every_run_has_its_recording(reproduced: Path) -> None:
    runs = sorted((reproduced / "runs").iterdir())
    assert len(runs) == 6
    for r in runs:
        for f in ("metrics.json", "trace.parquet", "recording.rrd"):
            assert (r / f).stat().st_size > 0, (r.name, f)
    for f in ("fig8-compare.rrd", "fig9-compare.rrd", "fig12-compare.rrd"):
        assert (reproduced / f).stat().st_size > 0


def test_every_report_row_has_a_simulation_value(reproduced: Path) -> None:
    text = (reproduced / "report.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| quantity")]
    assert len(rows) >= 15
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) >= 4, row
        sim = cells[2]
        assert sim and sim != "n/a", row
        assert any(ch.isdigit() for ch in sim) or sim in ("stable", "unstable"), row


def test_reproduce_refuses_an_occupied_folder(reproduced: Path) -> None:
    """A second reproduction into the same folder is refused (exit 2, one line) unless --overwrite."""
    before = (reproduced / "report.md").stat().st_mtime_ns
    p = subprocess.run([sys.executable, "-m", "pr_sim.cli.main", "reproduce", "--out", str(reproduced)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith("pr-sim: error: ") and "--overwrite" in p.stderr and p.stderr.count("\n") == 1
    assert (reproduced / "report.md").stat().st_mtime_ns == before
