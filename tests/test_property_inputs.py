"""Property tests of the parameter parser and the scenario loader (hypothesis).

Random ``--set`` keys and values, and random TOML documents, are either
accepted and run (exit 0 or 1, a metrics.json written) or refused with exit
status 2 and exactly one line ``pr-sim: error: ...`` with nothing written;
never a traceback, never another exit status.
"""
from __future__ import annotations

import json
import math
import string
from pathlib import Path

from hypothesis import HealthCheck, event, given, settings, strategies as st

from pr_sim.cli.main import main as cli_main
from pr_sim.experiment.params import PARAMS

KEYS = st.one_of(st.sampled_from(sorted(PARAMS)), st.text(string.ascii_letters + "_", min_size=1, max_size=12),
                 st.text(min_size=0, max_size=8))
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**20, 10**20).map(str),
                   st.sampled_from(["true", "false", "nan", "-0", "1e-300", "1e400", "", " ", "flat", "bump",
                                    "fig4", "lateral-accel", "x.py:C", "0.0025", "3600.0001"]),
                   st.text(max_size=10))
def _valid(key: str) -> st.SearchStrategy:
    """Values of ``key`` inside its accepted range (as the command line would give them)."""
    p = PARAMS[key]
    if p.choices:
        return st.sampled_from(p.choices)
    if p.type is bool:
        return st.sampled_from(["true", "false"])
    if p.type is str:
        return st.just("")
    lo = 0.0 if p.lo is None else p.lo
    hi = lo + 10.0 if p.hi is None else p.hi
    if p.type is int:
        return st.integers(int(lo), int(min(hi, lo + 50))).map(str)
    return st.floats(lo, min(hi, lo + 5.0), exclude_min=p.open_lo).map(repr)


RUNNABLE = sorted(k for k in PARAMS if k not in ("model", "controller", "roll_controller", "duration", "timestep",
                                                  "pose_stride", "payload_time"))
VALID_PAIRS = st.sampled_from(RUNNABLE).flatmap(lambda k: st.tuples(st.just(k), _valid(k)))
SAFE = {"duration": "0.02"}
"""Every accepted case is run; a short duration keeps the campaign's cost down (unless the key is duration)."""

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _cli(capsys, args: list[str]) -> tuple[int, str]:
    capsys.readouterr()
    try:
        rc = cli_main(args)
    except SystemExit as exc:  # argparse
        rc = exc.code
    return rc, capsys.readouterr().err


def _judge(rc: int, err: str, out: Path) -> None:
    event("refused" if rc == 2 else "accepted and run")
    assert "Traceback" not in err, err
    if rc == 2:
        lines = err.strip("\n").splitlines()
        assert len(lines) == 1 and lines[0].startswith("pr-sim: error: "), err
        assert not (out / "metrics.json").exists()
    else:
        assert rc in (0, 1), (rc, err)
        rec = json.loads((out / "metrics.json").read_text())
        assert rec["status"] in ("ok", "fell", "diverged", "controller-error")


@SETTINGS
@given(pairs=st.lists(st.one_of(st.tuples(KEYS, VALUES), VALID_PAIRS, VALID_PAIRS), min_size=1, max_size=3))
def test_random_set_overrides_are_run_or_refused_in_one_line(capsys, tmp_path_factory, pairs):
    out = tmp_path_factory.mktemp("set") / "o"
    sets = [f"{k}={v}" for k, v in pairs if k not in ("model", "controller", "roll_controller")] or ["seed=1"]
    keys = {s.split("=", 1)[0].strip() for s in sets}
    extra = [f"{k}={v}" for k, v in SAFE.items() if k not in keys]
    argv = ["run", "stand-still", "--no-recording", "--out", str(out)]
    for s in sets + extra:
        argv += ["--set", s]
    rc, err = _cli(capsys, argv)
    _judge(rc, err, out)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


SCALARS = st.one_of(st.booleans(), st.integers(-10**6, 10**6), st.floats(), st.text(max_size=8))
TABLE = st.dictionaries(st.one_of(st.sampled_from(sorted(PARAMS)), st.text(string.ascii_lowercase, min_size=1,
                                                                             max_size=8)),
                        st.one_of(SCALARS, st.lists(SCALARS, max_size=3)), max_size=4)


@st.composite
def documents(draw) -> str:
    lines = []
    if draw(st.sampled_from([True, True, True, False])):
        lines.append(f"description = {_toml_value(draw(st.one_of(st.just('random'), st.text(max_size=20), SCALARS)))}")
    extras = draw(st.dictionaries(st.sampled_from(["seed", "duration", "extra", "bounds", "params"]), SCALARS,
                                  max_size=2)) if draw(st.sampled_from([False, False, True])) else {}
    for k, v in extras.items():
        lines.append(f"{k} = {_toml_value(v)}")
    params = draw(TABLE) if draw(st.sampled_from([False, False, True])) else {}
    for k, v in draw(st.lists(VALID_PAIRS, max_size=3)):
        params[k] = PARAMS[k].type(v) if PARAMS[k].type is not bool else v == "true"
    params.pop("model", None), params.pop("controller", None), params.pop("roll_controller", None)
    lines.append("[params]")
    if "duration" not in params:
        lines.append("duration = 0.02")
    lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in params.items()]
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):
        lines.append("[[disturbances]]")
        d = draw(st.dictionaries(st.sampled_from(["kind", "t", "duration", "force", "torque", "body", "x"]),
                                 st.one_of(SCALARS, st.lists(st.floats(-50, 50), min_size=0, max_size=4)),
                                 max_size=5))
        lines += [f"{k} = {_toml_value(v)}" for k, v in d.items()]
    if draw(st.booleans()):
        lines.append("[bounds]")
        for m, spec in draw(st.dictionaries(st.sampled_from(["max_abs_roll", "status", "min_fz", "nope"]),
                                            st.dictionaries(st.sampled_from(["max", "min", "abs_max", "equals", "x"]),
                                                            SCALARS, max_size=2), max_size=2)).items():
            inner = ", ".join(f"{k} = {_toml_value(v)}" for k, v in spec.items())
            lines.append(f"{m} = {{ {inner} }}")
    text = "\n".join(lines) + "\n"
    if draw(st.sampled_from([False] * 7 + [True])):  # now and then, a broken document
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.sampled_from(["[", "=", "\x00", "\"", "]]", "\ufffe"])) + text[cut:]
    return text


@SETTINGS
@given(doc=documents())
def test_random_scenario_files_are_run_or_refused_in_one_line(capsys, tmp_path_factory, doc):
    d = tmp_path_factory.mktemp("toml")
    path = d / "random.toml"
    path.write_text(doc, encoding="utf-8", errors="surrogatepass")
    rc, err = _cli(capsys, ["run", str(path), "--no-recording", "--out", str(d / "o")])
    _judge(rc, err, d / "o")


@SETTINGS
@given(doc=documents())
def test_random_scenarios_through_the_api_raise_only_input_errors(doc):
    import tomllib

    from pr_sim.errors import InputError
    from pr_sim.experiment.scenario import Scenario

    try:
        raw = tomllib.loads(doc)
    except tomllib.TOMLDecodeError:
        return
    try:  # anything but an InputError escaping here fails the test
        Scenario.from_mapping(raw, "random")
        event("accepted")
    except InputError:
        event("refused")
