"""One headless OpenGL context per process (moderngl on EGL; Mesa llvmpipe on CPU machines).

If the GL stack is missing, :func:`context` raises :class:`RendererUnavailable` whose message is one line
naming the package to install (no traceback at the CLI).
"""
from __future__ import annotations

import ctypes.util
import os

_CTX = None

# Debian packages that provide what EGL rendering needs (installed by `make install` / .ci/run)
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1"


class RendererUnavailable(RuntimeError):
    """The OpenGL renderer cannot start; the message names the missing package."""


def _missing_library() -> str | None:
    for lib, pkg in (("EGL", "libegl1 (and libegl-mesa0)"), ("GL", "libgl1"), ("gbm", "libgbm1")):
        if ctypes.util.find_library(lib) is None:
            return pkg
    return None


def context():
    """The process's moderngl context (created on first use, ~0.3 s). Sets LP_NUM_THREADS=1 unless set."""
    global _CTX
    if _CTX is not None:
        return _CTX
    os.environ.setdefault("LP_NUM_THREADS", "1")
    try:
        import moderngl
    except ImportError:
        raise RendererUnavailable("wzbench.sensors needs the Python package moderngl: "
                                  "pip install 'moderngl>=5.10' (or make install)") from None
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # noqa: BLE001 - turned into one line naming the package
        pkg = _missing_library()
        if pkg is not None:
            raise RendererUnavailable(f"no EGL/OpenGL library: install the Debian package {pkg} "
                                      f"(apt-get install {EGL_PACKAGES})") from None
        raise RendererUnavailable(f"cannot create a headless EGL OpenGL 3.3 context ({str(exc).splitlines()[0]}); "
                                  f"install the Debian packages {EGL_PACKAGES}") from None
    _CTX = ctx
    return ctx


def renderer_name() -> str:
    ctx = context()
    return f"{ctx.info.get('GL_RENDERER', '?')} (GL {ctx.version_code})"
