"""Loading a user's ``FILE.py:NAME`` reference: the one loader for user files.

A controller file is Python code run with the user's rights (see the README,
"Your own controller").
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from pr_sim.errors import InputError, one_line


def is_file_ref(value: object) -> bool:
    """True for a ``FILE.py:NAME`` reference to a user's file."""
    return isinstance(value, str) and ":" in value and value.rpartition(":")[0].endswith(".py")


def split_ref(ref: str) -> tuple[Path, str]:
    """(FILE, NAME) of ``FILE.py:NAME``."""
    path, _, name = ref.rpartition(":")
    return Path(path), name


_MODULES: dict[tuple[str, int, int], ModuleType] = {}


def load_module(file: Path, what: str) -> ModuleType:
    """Import ``file`` once per process (per path, size and modification time).

    Whatever the file raises while it is imported (any ``BaseException`` but
    a real ``KeyboardInterrupt``) is a one-line :class:`InputError`.

    The module is in ``sys.modules`` while it executes, so ``from __future__
    import annotations`` with ``@dataclass`` works in a user's file.
    """
    from pr_sim.paths import existing_file

    existing_file(file, what)
    st = file.stat()
    key = (str(file.resolve()), st.st_size, st.st_mtime_ns)
    if key in _MODULES:
        return _MODULES[key]
    name = f"pr_sim_user_{file.stem}_{abs(hash(key)):x}"
    spec = importlib.util.spec_from_file_location(name, file)
    if spec is None or spec.loader is None:
        raise InputError(f"{what} file {file} cannot be imported")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except SystemExit as exc:
        del sys.modules[name]
        raise InputError(f"{what} file {file} exited (SystemExit {exc.code!r}) while it was loaded") from None
    except KeyboardInterrupt:  # a real Ctrl-C while the file was imported
        del sys.modules[name]
        raise
    except BaseException as exc:  # Exception, GeneratorExit, a user's BaseException subclass
        del sys.modules[name]
        raise InputError(f"{what} file {file} failed to import: {_describe(exc)}") from None
    _MODULES[key] = mod
    return mod


def _describe(exc: BaseException) -> str:
    text = one_line(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load_ref(ref: str, what: str) -> Any:
    """The object NAME of ``FILE.py:NAME`` (a class, a factory or an instance)."""
    file, name = split_ref(ref)
    mod = load_module(file, what)
    if not name.isidentifier() or not hasattr(mod, name):
        raise InputError(f"{what} file {file} has no class '{name}'")
    return getattr(mod, name)
