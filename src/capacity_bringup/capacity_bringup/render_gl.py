"""Headless OpenGL for the videos of :mod:`capacity_bringup.render`: an offscreen context and its check.

``MUJOCO_GL=egl`` (default here) with Mesa's EGL and its software rasteriser llvmpipe when there is
no GPU (Debian: libegl1, libegl-mesa0, libgl1-mesa-dri; a GPU's EGL driver is used when present);
``MUJOCO_GL=osmesa`` (Debian libosmesa6) works too. Importing this module imports mujoco without
letting it pick a backend (see below), so it comes before any other import of mujoco in the
renderer's modules.
"""
from __future__ import annotations

import os
import sys
from typing import Dict, Optional, Tuple

if 'mujoco' not in sys.modules:
    # The renderer makes its own headless context (mujoco.egl / mujoco.osmesa, see _gl_context), so
    # mujoco's import need not pick one: with MUJOCO_GL naming a backend whose system library is
    # missing, that import itself fails (AttributeError deep in PyOpenGL), not just rendering.
    _MUJOCO_GL = os.environ.get('MUJOCO_GL')
    os.environ['MUJOCO_GL'] = 'disable'
    try:
        import mujoco  # noqa: F401
    finally:
        if _MUJOCO_GL is None:
            del os.environ['MUJOCO_GL']
        else:
            os.environ['MUJOCO_GL'] = _MUJOCO_GL

__all__ = ['BACKENDS', 'BackendUnavailable', 'gl_backend', 'backend_available']

BACKENDS = ('egl', 'osmesa')


class BackendUnavailable(RuntimeError):
    """No headless OpenGL context could be made (exit 1)."""


def gl_backend() -> str:
    """The headless backend to use: ``$MUJOCO_GL`` when it is egl or osmesa, else egl."""
    value = os.environ.get('MUJOCO_GL', '').strip().lower()
    return value if value in BACKENDS else 'egl'


def _gl_context(width: int, height: int, backend: Optional[str] = None):
    backend = backend or gl_backend()
    try:
        if backend == 'osmesa':
            from mujoco.osmesa import GLContext
        else:
            from mujoco.egl import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
        return ctx
    except Exception as err:   # ImportError, OSError (no libEGL), EGL errors: all mean "not here"
        hint = ('libosmesa6' if backend == 'osmesa' else 'libegl1 libegl-mesa0 libgl1-mesa-dri')
        text = ' '.join(str(err).split()) or type(err).__name__
        raise BackendUnavailable(f'no headless OpenGL (MUJOCO_GL={backend}): {text} '
                                 f'(Debian packages: {hint})') from None


_BACKEND_STATUS: Dict[str, Tuple[bool, str]] = {}


def backend_available(backend: Optional[str] = None) -> Tuple[bool, str]:
    """(True, renderer string) when an offscreen context and a MuJoCo render work here, else
    (False, why). Cached per process."""
    backend = backend or gl_backend()
    if backend not in _BACKEND_STATUS:
        try:
            ctx = _gl_context(16, 16, backend)
            try:
                from OpenGL import GL
                name = GL.glGetString(GL.GL_RENDERER)
                _BACKEND_STATUS[backend] = (True, name.decode() if name else backend)
            finally:
                ctx.free()
        except BackendUnavailable as err:
            _BACKEND_STATUS[backend] = (False, str(err))
        except Exception as err:  # noqa: BLE001 - a broken driver is "unavailable" too
            _BACKEND_STATUS[backend] = (False, f'{type(err).__name__}: {err}')
    return _BACKEND_STATUS[backend]
