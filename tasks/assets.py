"""Where the project's data files live: in a checkout, an editable install or an installed wheel.

Data ships inside regular packages, so `importlib.resources.files(...)` is a real folder on any file-system install:
- the MJCF models: the checkout's `models/` is installed as the package `tasks.models` (setup.py maps it);
- the LIRC remote and the bridge sketch: `tasks/hardware/lircd/`, `tasks/hardware/firmware/` (package data).
A zipped install has no real folder; `as_file` then extracts the one file asked for (MuJoCo and lircd need real paths).
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.resources
from pathlib import Path

_CHECKOUT_MODELS = Path(__file__).resolve().parent.parent / "models"
_EXTRACTED = contextlib.ExitStack()  # files extracted from a zipped install stay until the interpreter exits
atexit.register(_EXTRACTED.close)


def resource_path(package: str, *parts: str) -> Path:
    """A real file-system path of the data file `parts` under `package`, raising a clear error if it is missing."""
    ref = importlib.resources.files(package).joinpath(*parts)
    if not ref.is_file():
        raise FileNotFoundError(f"data file not found: {'/'.join(parts)} in package {package} ({ref})")
    if isinstance(ref, Path):
        return ref
    return _EXTRACTED.enter_context(importlib.resources.as_file(ref))


def models_dir() -> Path:
    """Return the folder holding `robosapien/`, `field/` and `scene.xml`."""
    try:
        ref = importlib.resources.files("tasks.models")
    except ModuleNotFoundError:  # a checkout on sys.path without an install: models/ beside tasks/
        return _CHECKOUT_MODELS
    if not isinstance(ref, Path):
        raise RuntimeError(f"tasks.models is not on a file system ({ref!r}); MuJoCo's <include> needs real folders: "
                           "install the wheel unzipped (pip install does)")
    return ref


def model_path(*parts: str) -> Path:
    """Path of a file under models/, raising a clear error if it is missing."""
    path = models_dir().joinpath(*parts)
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    return path


def hardware_path(*parts: str) -> Path:
    """Path of a file under tasks/hardware/, e.g. `hardware_path("lircd", "robosapien.lircd.conf")`."""
    return resource_path("tasks.hardware", *parts)
