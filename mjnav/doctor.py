"""`mjnav doctor`: the software mjnav runs on here and whether off-screen rendering works (for bug reports)."""

from __future__ import annotations

import os
import platform
import time
from importlib.metadata import PackageNotFoundError, version

from mjnav.recording import versions

SIZE = 32  # px: the test frame is SIZE x SIZE
# one lit sphere in front of the default free camera: a working renderer gives a frame that is not all black
TINY_MODEL = '<mujoco><worldbody><light pos="0 0 2"/><geom type="sphere" size="0.1"/></worldbody></mujoco>'


def report() -> tuple[list[tuple[str, str]], bool]:
    """(label, value) lines, and whether the test frame rendered."""
    found = versions()
    rendering, ok = render_check()
    lines = [("mjnav", found["mjnav"]), ("mujoco", found["mujoco"]), ("numpy", found["numpy"]),
             ("numba", installed("numba")), ("osqp", installed("osqp")), ("python", found["python"]),
             ("platform", platform.platform()), ("MUJOCO_GL", os.environ.get("MUJOCO_GL", "(unset)")),
             ("OpenGL", gl_strings()), ("rendering", rendering)]
    return lines, ok


def installed(distribution: str) -> str:
    try:
        return version(distribution)
    except PackageNotFoundError:
        return "not installed"


def gl_strings() -> str:
    """Vendor, renderer and version of the GL context MuJoCo makes off-screen (through PyOpenGL, which it
    depends on); else why not."""
    import mujoco

    try:
        from OpenGL import GL

        context = mujoco.GLContext(SIZE, SIZE)
    except Exception as err:  # no backend, no PyOpenGL: the report says so
        return f"unavailable ({type(err).__name__}: {err})"
    try:
        context.make_current()
        names = (GL.GL_VENDOR, GL.GL_RENDERER, GL.GL_VERSION)
        return " | ".join(str((GL.glGetString(name) or b"?").decode()) for name in names)
    except Exception as err:
        return f"unavailable ({type(err).__name__}: {err})"
    finally:
        context.free()


def render_check() -> tuple[str, bool]:
    """Render one SIZE x SIZE frame of TINY_MODEL with `mujoco.Renderer`: ("ok (... ms)", True) or the error."""
    import mujoco

    started = time.perf_counter()
    try:
        model = mujoco.MjModel.from_xml_string(TINY_MODEL)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with mujoco.Renderer(model, SIZE, SIZE) as renderer:
            renderer.update_scene(data)
            frame = renderer.render()
    except Exception as err:
        return f"FAILED: {type(err).__name__}: {err}", False
    ms = (time.perf_counter() - started) * 1e3
    if frame.shape != (SIZE, SIZE, 3) or not frame.any():
        return f"FAILED: the frame is blank or of shape {frame.shape}", False
    return f"ok ({SIZE}x{SIZE} frame in {ms:.0f} ms)", True
