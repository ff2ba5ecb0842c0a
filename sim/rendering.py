"""Offscreen rendering of several cameras into viewports of one buffer, read back once.

Software EGL (llvmpipe) pays a fixed cost per render pass and per read-back, so every
camera of a frame is drawn into its own viewport of one offscreen framebuffer and the
pixels come back with one ``mjr_readPixels``.

Fork safety: a GL context (and Mesa's EGL display, whose llvmpipe threads do not survive a
``fork``) cannot be used in a child process. The context is created lazily, in the process
that first renders, and recreated when ``os.getpid()`` changed; a child whose parent had
initialised the EGL device display opens Mesa's surfaceless display instead (the inherited
one would hang in ``swrast_dri.so``). So ``gymnasium.vector.AsyncVectorEnv`` works with the
default ``fork`` start method.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.errors import RenderError

_PACKAGE_HINT = {
    "egl": "install the system packages libegl1 and libgl1-mesa-dri (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri)",
    "osmesa": "install libosmesa6 (apt-get install libosmesa6) or use MUJOCO_GL=egl with libegl1 libgl1-mesa-dri",
    "glfw": "no display: set MUJOCO_GL=egl and install libegl1 libgl1-mesa-dri, or install libglfw3 with an X display",
}


@dataclass(frozen=True)
class View:
    """One camera drawn into one viewport: a model camera id and its rectangle in the buffer."""

    camera_id: int
    left: int
    bottom: int
    width: int
    height: int


def backend() -> str:
    """The OpenGL backend MuJoCo uses in this process."""
    return os.environ.get("MUJOCO_GL", "glfw").lower() or "glfw"


_EGL_PLATFORM_SURFACELESS_MESA = 0x31DD


class _ForkState:
    """Which EGL displays this process inherited from its parent (process-wide, as libEGL's are).

    ``inherited`` holds "device" and/or "surfaceless": displays a parent had initialised
    before forking this process, unusable here.
    """

    inherited: frozenset[str] = frozenset()
    surfaceless = None  # the surfaceless display this process opened, if any


def _after_fork_in_child() -> None:
    """Forget the parent's EGL display (mujoco.egl would reuse it and hang) and note its kind."""
    import sys

    egl = sys.modules.get("mujoco.egl")
    kinds = set(_ForkState.inherited)
    current = getattr(egl, "EGL_DISPLAY", None) if egl is not None else None
    if _ForkState.surfaceless is not None:
        kinds.add("surfaceless")
    elif current is not None:
        kinds.add("device")
    if current is not None:
        egl.EGL_DISPLAY = None
    _ForkState.surfaceless = None
    _ForkState.inherited = frozenset(kinds)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _prepare_egl_display() -> None:
    """In a forked child of a process that rendered, give mujoco.egl a display of its own."""
    if backend() != "egl" or not _ForkState.inherited:
        return
    import mujoco.egl as egl

    if egl.EGL_DISPLAY is not None:
        return
    if "surfaceless" in _ForkState.inherited:
        raise RenderError(
            "this process was forked from one that had already rendered after a fork itself; "
            "Mesa's EGL displays do not survive a second fork: create the simulators after the "
            "fork, or use the 'spawn' start method", field="MUJOCO_GL", value=backend())
    from mujoco.egl import egl_ext as EGL

    try:
        display = EGL.eglGetPlatformDisplayEXT(_EGL_PLATFORM_SURFACELESS_MESA, None, None)
        ok = display != EGL.EGL_NO_DISPLAY and bool(EGL.eglInitialize(display, None, None))
    except Exception:  # PyOpenGL raises GLError subclasses or returns failure, by configuration
        ok = False
    if not ok:
        raise RenderError("no EGL display in a forked process (the parent's cannot be reused, and Mesa's "
                          "surfaceless platform is missing): create the simulators after the fork, or use "
                          "the 'spawn' start method", field="MUJOCO_GL", value=backend())
    egl.EGL_DISPLAY = display
    _ForkState.surfaceless = display


def _check_backend() -> None:
    """Fail early, without creating a GL context, where the backend cannot work at all."""
    name = backend()
    if name == "glfw" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RenderError(f"no OpenGL for offscreen rendering (no DISPLAY for glfw); {_PACKAGE_HINT[name]}",
                          field="MUJOCO_GL", value=name)


class MultiViewRenderer:
    """Renders a list of :class:`View` s of a model into one buffer and returns the RGB pixels.

    The model must declare ``<global offwidth offheight>`` at least as large as the
    union of the viewports. Geom groups in ``hidden_groups`` are not drawn (the robot).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, hidden_groups: tuple[int, ...] = (),
                 cull_groups: tuple[int, ...] = (), cull_distance_m: float | None = None) -> None:
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise RenderError(
                f"buffer {width}x{height} exceeds the model's offscreen size "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}",
                field="offwidth/offheight",
                value=(width, height),
            )
        _check_backend()
        self.model = model
        self.width = width
        self.height = height
        self._ctx = None
        self._con = None
        self._scene = None
        self._pid: int | None = None  # the process that owns _ctx / _con
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._buffer = np.zeros((height, width, 3), np.uint8)
        self._full = mujoco.MjrRect(0, 0, width, height)
        # geoms (of these groups) outside a view's frustum are left out of that view's pass:
        # llvmpipe pays ~10 us per drawn geom per pass
        cullable = np.isin(model.geom_group, cull_groups) & (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)  # planes: rbound 0
        self._cull = np.flatnonzero(cullable)
        self._cull_group = model.geom_group[self._cull].copy()
        self._cull_radius = model.geom_rbound[self._cull].copy()
        self._hidden = hidden_groups[0] if hidden_groups else 5
        # ... and (with cull_distance_m) those whose bounding sphere lies wholly beyond that
        # distance: at city scale MuJoCo would otherwise draw every building of the town
        if cull_distance_m is not None and not (np.isfinite(cull_distance_m) and cull_distance_m > 0):
            raise RenderError("must be a finite distance > 0 (m) or None", field="cull_distance_m", value=cull_distance_m)
        self._cull_distance = cull_distance_m
        self.drawn_geoms = 0  # geoms in the last view's scene (what the pass drew)
        for g in hidden_groups:
            self._option.geomgroup[g] = 0

    def _ensure_context(self) -> None:
        if self._con is not None and self._pid == os.getpid():
            return
        self._drop_inherited()
        try:
            _prepare_egl_display()
            ctx = mujoco.GLContext(self.width, self.height)
            ctx.make_current()
            con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except RenderError:
            raise
        except Exception as exc:  # the GL libraries raise many different types
            hint = _PACKAGE_HINT.get(backend(), _PACKAGE_HINT["egl"])
            raise RenderError(f"no OpenGL for offscreen rendering ({exc}); {hint}", field="MUJOCO_GL", value=backend()) from exc
        self._ctx = ctx
        self._con = con
        self._pid = os.getpid()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(self.model, maxgeom=max(1000, 2 * self.model.ngeom))

    def _drop_inherited(self) -> None:
        """Forget GL objects a parent process created (after ``fork``) without touching its context.

        With no context current, the GL deletes in ``mjr_freeContext`` are no-ops, so only
        host memory is released; the parent's context itself is left alone.
        """
        if self._con is None or self._pid == os.getpid():
            return
        if backend() == "egl":
            from mujoco.egl import egl_ext as EGL

            EGL.eglReleaseThread()
            if hasattr(self._ctx, "_context"):
                self._ctx._context = None  # mujoco.egl.GLContext: do not destroy it on another display
        self._con.free()
        self._con = self._ctx = self._scene = None

    def render(self, data: mujoco.MjData, views: list[View] | tuple[View, ...]) -> np.ndarray:
        """Draw every view and return the whole buffer (H, W, 3) uint8, row 0 at the top.

        The returned array is reused by the next call: copy what you keep.
        """
        self._ensure_context()
        self._ctx.make_current()
        cam = self._camera
        m = self.model
        try:
            for view in views:
                cam.fixedcamid = view.camera_id
                if len(self._cull):
                    m.geom_group[self._cull] = np.where(self._in_view(data, view), self._cull_group, self._hidden)
                # the scene per view (a few us): culled geoms drop out, the headlight follows the camera
                mujoco.mjv_updateScene(m, data, self._option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
                self.drawn_geoms = int(self._scene.ngeom)
                mujoco.mjr_render(mujoco.MjrRect(view.left, view.bottom, view.width, view.height), self._scene, self._con)
        finally:
            if len(self._cull):
                m.geom_group[self._cull] = self._cull_group
        mujoco.mjr_readPixels(self._buffer, None, self._full, self._con)
        return self._buffer[::-1]

    def _in_view(self, data: mujoco.MjData, view: View) -> np.ndarray:
        """Which cullable geoms' bounding spheres touch the view frustum (conservative)."""
        cid = view.camera_id
        rot = data.cam_xmat[cid].reshape(3, 3)
        rel = (data.geom_xpos[self._cull] - data.cam_xpos[cid]) @ rot  # camera frame: x right, y up, -z ahead
        depth = -rel[:, 2]
        ty = np.tan(np.radians(self.model.cam_fovy[cid]) / 2)
        tx = ty * view.width / view.height
        r = self._cull_radius
        inside = ((depth > -r) & (np.abs(rel[:, 0]) <= depth * tx + r * np.sqrt(1 + tx * tx))
                  & (np.abs(rel[:, 1]) <= depth * ty + r * np.sqrt(1 + ty * ty)))
        if self._cull_distance is not None:
            inside &= np.einsum("ij,ij->i", rel, rel) <= (self._cull_distance + r) ** 2
        return inside

    def close(self) -> None:
        """Free the GL resources (also done at garbage collection)."""
        self._drop_inherited()
        if self._con is not None:
            # GL object names are per context: freeing while another renderer's context is
            # current would delete THAT renderer's buffers and textures (silent blank frames)
            if self._ctx is not None:
                self._ctx.make_current()
            self._con.free()
            self._con = None
        if self._ctx is not None:
            try:
                self._ctx.free()
            except Exception:
                pass
            self._ctx = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def apply_render_settings(spec: mujoco.MjSpec, offwidth: int, offheight: int) -> None:
    """Settings that suit software EGL: no shadow maps, no multisampling, a big enough buffer."""
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.global_.offwidth = max(int(offwidth), 64)
    spec.visual.global_.offheight = max(int(offheight), 64)
