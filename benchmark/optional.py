"""Optional dependencies: which extra of ``shifts-bench`` brings each, and one clear error when one is missing.

A plain ``pip install shifts-bench`` scores, validates, converts and ranks (``bench evaluate``,
``bench leaderboard``). Drawing the HTML report, training the baselines, simulating the benchmark (on
a cluster too), rendering rasters and serving a challenge need the extras of ``pyproject.toml``; :data:`EXTRAS` mirrors them
(a test keeps the two in step). A command that needs one checks it first with :func:`require` and raises
:class:`MissingDependencyError` naming what to install; :func:`missing_module_error` turns an
``import`` that failed deeper down into the same error.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence

from benchmark.errors import BenchmarkError

PACKAGE = "shifts-bench"

# extra -> (import name, distribution) of each optional module it brings, in the order of pyproject.toml
EXTRAS: dict[str, tuple[tuple[str, str], ...]] = {
    "torch": (("torch", "torch"),),
    "sim": (("sumo", "eclipse-sumo"), ("sumolib", "sumolib"), ("libsumo", "libsumo"),
            ("cv2", "opencv-python-headless"), ("pyarrow", "pyarrow")),
    "render": (("cv2", "opencv-python-headless"),),
    "report": (("matplotlib", "matplotlib"), ("pyarrow", "pyarrow")),
    "cluster": (("dask", "dask"), ("distributed", "distributed")),
    "serve": (("starlette", "starlette"), ("uvicorn", "uvicorn"), ("sqlalchemy", "sqlalchemy"),
              ("jinja2", "jinja2"), ("python_multipart", "python-multipart"), ("matplotlib", "matplotlib")),
}


class MissingDependencyError(BenchmarkError):
    """An optional module a command needs is not installed; ``str()`` says what to ``pip install``.

    Attributes:
        modules: import names of the missing modules.
        extras: the extras of ``shifts-bench`` that bring them.
    """

    def __init__(self, purpose: str, modules: Sequence[str], extras: Sequence[str]) -> None:
        self.modules = tuple(modules)
        self.extras = tuple(dict.fromkeys(extras))
        names = ", ".join(f"{_distribution(m)} (import {m!r})" if _distribution(m) != m else m for m in self.modules)
        which = ("which is not installed; install it" if len(self.modules) == 1
                 else "which are not installed; install them")
        super().__init__(f"{purpose} needs {names}, {which} with: pip install '{PACKAGE}[{','.join(self.extras)}]'")


def _distribution(module: str) -> str:
    for modules in EXTRAS.values():
        for name, distribution in modules:
            if name == module:
                return distribution
    return module


def is_installed(module: str) -> bool:
    """Whether ``module`` (an import name) can be imported, without importing it."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package that is missing, or a module without a spec
        return False


def require(*extras: str, purpose: str, modules: Sequence[str] | None = None) -> None:
    """Raise :class:`MissingDependencyError` unless every module of ``extras`` is installed.

    Args:
        extras: names of :data:`EXTRAS`; the advice installs those of them with a missing module.
        purpose: what needs them, as the start of the message (``"the HTML report's figures"``).
        modules: check only these import names of the extras (e.g. ``("matplotlib",)`` of ``"report"``).

    Raises:
        MissingDependencyError: naming every missing module at once, and the extras to install.
        KeyError: an extra that :data:`EXTRAS` does not list (a mistake in the caller).
    """
    missing: dict[str, str] = {}  # module -> the first of ``extras`` that brings it
    for extra in extras:
        for module, _ in EXTRAS[extra]:
            if (modules is None or module in modules) and module not in missing and not is_installed(module):
                missing[module] = extra
    if missing:
        raise MissingDependencyError(purpose, list(missing), list(missing.values()))


def missing_module_error(error: ImportError, purpose: str) -> MissingDependencyError | None:
    """The :class:`MissingDependencyError` for an import of an optional module that failed, else None.

    Args:
        error: as raised by ``import`` (``error.name`` is the module that could not be found).
        purpose: what needed it, as the start of the message.

    Returns:
        The error advising the smallest extra that brings the module, or None when the module is none of
        :data:`EXTRAS` (a broken install, not a missing extra).
    """
    top = (getattr(error, "name", None) or "").partition(".")[0]
    bringing = [extra for extra, modules in EXTRAS.items() if any(name == top for name, _ in modules)]
    if not bringing:
        return None
    return MissingDependencyError(purpose, [top], [min(bringing, key=lambda extra: len(EXTRAS[extra]))])
