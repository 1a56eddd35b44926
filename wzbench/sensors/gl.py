"""One headless OpenGL context per process (moderngl on EGL; Mesa llvmpipe on CPU machines).

If the GL stack is missing, :func:`context` raises :class:`RendererUnavailable` whose message is one line
naming the package to install (no traceback at the CLI).
"""
from __future__ import annotations

import ctypes.util
import os

_CTX = None
LP_THREADS = "0"  # llvmpipe rasteriser threads per process: 0 = in the calling thread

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
    """The process's moderngl context (created on first use, ~0.3 s). Sets LP_NUM_THREADS=0 unless set:
    llvmpipe then rasterises in the calling thread (one core per process, no hand-off to a rasteriser thread;
    the images are bit-identical to any thread count)."""
    global _CTX
    if _CTX is not None:
        return _CTX
    os.environ.setdefault("LP_NUM_THREADS", LP_THREADS)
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


_VIEWPORT_INDEXED = None


def set_viewports(rects) -> None:
    """Viewport array entries 0..n-1 = rects [(x, y, w, h), ...] (glViewportIndexedf, GL 4.1 /
    ARB_viewport_array; moderngl has no binding, so it is fetched from EGL). moderngl's own `ctx.viewport`
    (glViewport) resets every entry, so call this after it."""
    global _VIEWPORT_INDEXED
    if _VIEWPORT_INDEXED is None:
        context()
        egl = ctypes.CDLL(ctypes.util.find_library("EGL"))
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        addr = egl.eglGetProcAddress(b"glViewportIndexedf")
        if not addr:
            raise RendererUnavailable("the OpenGL driver lacks glViewportIndexedf (GL 4.1 / ARB_viewport_array)")
        _VIEWPORT_INDEXED = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_float, ctypes.c_float, ctypes.c_float,
                                             ctypes.c_float)(addr)
    for i, (x, y, w, h) in enumerate(rects):
        _VIEWPORT_INDEXED(i, float(x), float(y), float(w), float(h))
