"""The README's command blocks run, in order, as written, in a fresh folder.

Rules (the README is written to them):

- every fenced ```bash block is run with ``bash -e -o pipefail``, in order,
  in one fresh folder (later blocks build on earlier ones), and must exit 0;
- blocks that install (``pip install``) are not run: this test runs inside the
  installed package, as CI's ``.ci/run`` has just done;
- a ```python block whose first line is ``# NAME.py ...`` is the file a user
  saves: it is written to NAME.py before the next blocks run;
- long runs are shortened only by ``PR_SIM_MAX_DURATION`` (the parameter
  resolver caps every duration at it), set here to 20 s.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
MAX_DURATION_S = "20"
_FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.S | re.M)


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block, in order."""
    return [(m.group(1), m.group(2)) for m in _FENCE.finditer(text)]


def _steps(text: str) -> list[tuple[str, str]]:
    """('file', name:body) and ('bash', body) steps in README order."""
    steps = []
    for lang, body in blocks(text):
        if lang == "python":
            m = re.match(r"#\s*([\w.-]+\.py)\b", body)
            if m:
                steps.append(("file", f"{m.group(1)}:{body}"))
        elif lang in ("bash", "sh") and "pip install" not in body:
            steps.append(("bash", body))
    return steps


def test_readme_has_runnable_examples() -> None:
    steps = _steps(README.read_text(encoding="utf-8"))
    commands = "\n".join(b for kind, b in steps if kind == "bash")
    for needed in ("pr-sim run flat-turn\n", "--compare", "pr-sim check", "--junit", "my_roll.py"):
        assert needed in commands, f"README examples lost {needed!r}"


def test_readme_blocks_run_in_order(tmp_path: Path) -> None:
    env = {**os.environ, "PR_SIM_MAX_DURATION": MAX_DURATION_S,
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("DISPLAY", None)
    ran = 0
    for kind, body in _steps(README.read_text(encoding="utf-8")):
        if kind == "file":
            name, _, text = body.partition(":")
            (tmp_path / name).write_text(text, encoding="utf-8")
            continue
        p = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", body], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, f"README block failed (exit {p.returncode}):\n{body}\n--- stdout\n" \
                                  f"{p.stdout[-3000:]}\n--- stderr\n{p.stderr[-3000:]}"
        assert "Traceback" not in p.stderr, p.stderr[-3000:]
        ran += 1
    assert ran >= 3
    # what the examples promise: distinct folders per command, a verdict, the CI reports
    runs = sorted(d.name for d in (tmp_path / "out").iterdir() if d.is_dir())
    assert "flat-turn" in runs and sum(r.startswith("flat-turn-") for r in runs) >= 3, runs
    import junitparser

    xml = junitparser.JUnitXml.fromfile(str(tmp_path / "out" / "check.xml"))
    cases = [c for suite in xml for c in suite]
    assert {c.name for c in cases} == {"stand-still", "bump"}


@pytest.mark.parametrize("body", [b for lang, b in blocks(README.read_text(encoding="utf-8")) if lang == "toml"][:1])
def test_readme_scenario_format_loads(tmp_path: Path, body: str) -> None:
    """The scenario format shown in the README is a scenario pr-sim accepts."""
    from pr_sim.experiment.scenario import load

    f = tmp_path / "mine.toml"
    f.write_text(body, encoding="utf-8")
    sc = load(str(f))
    assert sc.params["omega_ref"] == 1.6 and sc.disturbances
