"""``mujoco`` imported on first use: modules whose checks run before any simulation (a scenario's
``[[terrain]]`` and ``[person]`` tables, read by ``pr-sim list``) import it from here, so that checking
a scenario costs no MuJoCo import (about 0.5 s), and ``numpy`` likewise (``pr-sim list`` imports neither).
After the first use an attribute is kept on the stand-in, so later look-ups cost what a module's do."""
from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any


class _LazyModule(ModuleType):
    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        module = importlib.import_module(self._name)
        value = getattr(module, attr)
        setattr(self, attr, value)
        return value


mujoco = _LazyModule("mujoco")
numpy = _LazyModule("numpy")
