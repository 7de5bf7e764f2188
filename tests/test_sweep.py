"""`pr-sim sweep`: results independent of the number of workers, bad input refused before any run."""
from __future__ import annotations

import csv

import pytest

from pr_sim.cli.main import main
from pr_sim.errors import InputError
from pr_sim.experiment.sweep import combinations, folder_name, parse_axes

SETS = ["--set", "duration=2", "--set", "seed=1,2", "--set", "v_ref=0.5,1.0"]
FOLDERS = [f"duration=2,seed={s},v_ref={v}" for s in (1, 2) for v in ("0.5", "1.0")]


def _sweep(out, workers: int) -> int:
    return main(["sweep", "straight", *SETS, "--workers", str(workers), "--out", str(out)])


def test_one_and_two_workers_give_identical_results(tmp_path, capsys):
    rc1 = _sweep(tmp_path / "w1", 1)
    rc2 = _sweep(tmp_path / "w2", 2)
    capsys.readouterr()
    assert rc1 == rc2 == 1  # 2 s is shorter than straight's steady window: its speed bound cannot hold
    s1 = (tmp_path / "w1" / "summary.csv").read_text()
    s2 = (tmp_path / "w2" / "summary.csv").read_text()
    assert s1 == s2
    rows = list(csv.DictReader(s1.splitlines()))
    assert [(r["seed"], r["v_ref"]) for r in rows] == [("1", "0.5"), ("1", "1.0"), ("2", "0.5"), ("2", "1.0")]
    assert all(r["status"] == "ok" and r["passed"] == "false" for r in rows)
    assert all(float(r["min_fz"]) > 0 and float(r["max_abs_roll"]) < 0.02 for r in rows)
    for name in FOLDERS:
        a = (tmp_path / "w1" / name / "trace.parquet").read_bytes()
        b = (tmp_path / "w2" / name / "trace.parquet").read_bytes()
        assert a == b, name
        assert (tmp_path / "w1" / name / "metrics.json").is_file()
        assert not (tmp_path / "w1" / name / "recording.rrd").exists()  # recording is off by default
    # a sweep's run is bit for bit the same run made in this process (`pr-sim run`)
    from pr_sim.experiment.outputs import write
    from pr_sim.experiment.runner import execute

    run = execute("straight", {"duration": "2", "seed": "2", "v_ref": "1.0"})
    write(run, tmp_path / "here", recording=False)
    here = (tmp_path / "here" / "trace.parquet").read_bytes()
    assert here == (tmp_path / "w2" / FOLDERS[3] / "trace.parquet").read_bytes()


def test_bad_value_refused_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "bad"
    rc = main(["sweep", "straight", "--set", "duration=2", "--set", "v_ref=1.0,99", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "v_ref=99" in err and "out of range" in err
    assert not out.exists()


def test_same_sweep_resumes_another_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "s"
    args = ["sweep", "stand-still", "--set", "duration=0.5", "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    first = (out / "duration=0.5" / "metrics.json").stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 0  # the same sweep into the same folder: resumed, the finished run is not run again
    assert "1 of 1 run(s) done and verified, skipped" in capsys.readouterr().err
    assert (out / "duration=0.5" / "metrics.json").stat().st_mtime_ns == first
    other = ["sweep", "stand-still", "--set", "duration=0.6", "--workers", "1", "--out", str(out)]
    assert main(other) == 2  # another sweep: refused, nothing changed
    err = capsys.readouterr().err
    assert "--overwrite" in err and len(err.strip().splitlines()[-1]) > 0
    assert not (out / "duration=0.6").exists()
    assert main([*other, "--overwrite"]) == 0
    assert (out / "duration=0.6" / "metrics.json").is_file()


@pytest.mark.parametrize("sets, message", [
    (["v_ref=1", "v_ref=2"], "given twice"),
    (["v_ref=1,,2"], "empty value"),
    (["v_ref=1,1"], "listed twice"),
    (["v_ref"], "KEY=V1,V2"),
    ([], "at least one"),
])
def test_parse_errors(sets, message):
    with pytest.raises(InputError, match=message):
        parse_axes(sets)


def test_product_order_and_folders():
    combos = combinations(parse_axes(["a=1,2", "b=x,y/z"]))
    assert combos == [{"a": "1", "b": "x"}, {"a": "1", "b": "y/z"}, {"a": "2", "b": "x"}, {"a": "2", "b": "y/z"}]
    assert [folder_name(c) for c in combos] == ["a=1,b=x", "a=1,b=y_z", "a=2,b=x", "a=2,b=y_z"]
