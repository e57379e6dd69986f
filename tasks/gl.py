"""OpenGL for rendering: no GL backend is chosen and no GL context is made before the first frame.

Why (README, "Troubleshooting"): under `MUJOCO_GL=egl` on a machine without a GPU, EGL is Mesa's llvmpipe, which loads the
system's `libLLVM-NN.so`. triton (the default torch wheel's compiler, imported by stable-baselines3 at its first model)
carries its own, newer LLVM inside `libtriton.so`. When triton loads after Mesa, the dynamic linker binds triton's LLVM
references to the system's libLLVM, and the first static constructor of `libtriton.so` (a `cl::opt` registration)
crashes inside it: a segfault at `import triton`. Loaded the other way round, each keeps its own (libLLVM's symbols are
versioned, so Mesa still finds its own).

Two things here keep `tasks` out of that:
- `defer_dm_control_renderer()`: dm_control opens an EGL display as soon as it is imported under `MUJOCO_GL=egl`,
  although `tasks` never renders through dm_control. It is imported with its renderer deferred to the first frame
  that dm_control itself renders (then chosen from `MUJOCO_GL` as dm_control would).
- `renderer(...)`: every `mujoco.Renderer` of `tasks` is made here, or after `prepare_gl_context()`; where triton is
  installed and EGL is the backend, triton is loaded first (about 0.4 s, once).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from typing import Any

_MUJOCO_GL = "MUJOCO_GL"
_context_made = False  # whether this process has made a GL context (`renderer`, or dm_control's first frame)


def holds_gl_context() -> bool:
    """Whether this process has made a GL context through `tasks`. A process forked from it (a fork-started
    multiprocessing worker) then hangs in its first render under EGL, without an error: start workers with `spawn`."""
    return _context_made


def defer_dm_control_renderer() -> None:
    """Import dm_control's render module without letting it choose a GL backend or open a display.

    Call it before the first `import dm_control.mujoco`. If dm_control was imported already, its choice stands.
    """
    if "dm_control._render" in sys.modules:
        return
    requested = os.environ.get(_MUJOCO_GL)
    os.environ[_MUJOCO_GL] = "disable"
    try:
        from dm_control import _render
    finally:
        _restore(requested)
    _render.Renderer = _first_frame_chooses(_render)
    # What dm_control's own choice would name, for code that reads it before a frame (dm_control.viewer checks it).
    from dm_control._render import constants

    for names in (constants.GLFW, constants.EGL, constants.OSMESA, constants.NO_RENDERER):
        if (requested or "") in names:
            _render.BACKEND = names[0]
            _render.USING_GPU = names[0] in constants.EGL + constants.GLFW


def _restore(value: str | None) -> None:
    if value is None:
        os.environ.pop(_MUJOCO_GL, None)
    else:
        os.environ[_MUJOCO_GL] = value


def _first_frame_chooses(render_module: Any):
    """A stand-in for dm_control's `_render.Renderer` that runs dm_control's own backend choice at the first call."""

    def renderer(*args: Any, **kwargs: Any):
        global _context_made
        prepare_gl_context()
        _context_made = True
        importlib.reload(render_module)  # re-runs dm_control's selection under the MUJOCO_GL in force now
        return render_module.Renderer(*args, **kwargs)

    return renderer


def prepare_gl_context() -> None:
    """Load triton's LLVM before Mesa's, where both can end up in this process (see the module docstring)."""
    backend = os.environ.get(_MUJOCO_GL, "").strip().lower()
    if backend in ("egl", "osmesa") and "triton" not in sys.modules and importlib.util.find_spec("triton") is not None:
        importlib.import_module("triton")


def renderer(model: Any, height: int = 240, width: int = 320):
    """A `mujoco.Renderer` for `model`, made so that importing triton afterwards is safe."""
    import mujoco

    global _context_made
    prepare_gl_context()
    _context_made = True
    return mujoco.Renderer(model, height=height, width=width)
