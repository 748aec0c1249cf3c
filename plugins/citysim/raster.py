"""Rasterised rendering of a city with OpenGL (moderngl, headless EGL): the ray caster's frames, faster.

`RasterRenderer` draws the same triangle soup as `avos_plugins.citysim.render.Renderer` casts rays
at, with the same camera (OpenCV frame, pinhole, pixel centres), the same textures sampled the
same way (per-triangle affine map into the atlas, power-of-two tiles wrapped with bit masks,
nearest texel), the same fixed-point sun shading, sky gradient and analytic ground plane, and the
same haze, computed per vertex and interpolated across each triangle (the ray caster and the
open field look it up per pixel; see docs/citysim.md). One draw writes two render targets at once: RGB (RGBA8UI) and the packed instance and class
ids (R32I, exact per pixel); a full-screen pass then fills the pixels no triangle covered (sky,
the open field). The depth test runs on a 32-bit float depth buffer holding NEAR / z (reversed
depth, no far plane), so which surface wins a pixel does not depend on a near/far ratio; the
planar depth image is that buffer linearised.

On a machine without a GPU Mesa's llvmpipe rasterises on the CPU. All GL work of a process runs
on one thread that owns the context (EGL contexts are current on one thread at a time); callers
from any thread hand it their job and wait. Per-city GPU data (vertex buffer, atlas texture,
shadow map) is built once and kept on the city (released when the city is dropped).

Sun shadows are optional, as in the ray caster, here by a shadow map: one orthographic depth
map of the whole city from the sun (the sun and the city do not move), looked up per lit pixel.
"""
from __future__ import annotations

import atexit
import concurrent.futures as cf
import os
import queue
import threading
import weakref
from typing import Any, Callable, Optional

import numpy as np

from avos_core.types import Intrinsics, Pose
from avos_plugins.citysim.city import GROUND_Z, City
from avos_plugins.citysim.render import (HAZE_FAR, HAZE_M, HAZE_NEAR, HORIZON16, MAX_DEPTH, SKY_HORIZON, SKY_TOP, SUN, Renderer, tables)

NEAR = 1e-3  # metres: the near plane; there is no far plane (reversed float depth, NEAR / z)
SHADOW_RES = 4096  # shadow map side (texels) over the city's extent
CHUNK_M = 16.0  # metres: triangles are grouped in ground cells of this size, cells outside the view are not drawn
TALL_FIRST = True  # within a cell, draw the highest triangles first
FRONT_FACE = "cw"  # a triangle wound counter-clockwise about its normal appears clockwise in the window (rows run down)

_VS = """
#version 330
uniform vec3 eye;
uniform mat3 cam_from_world;
uniform vec4 proj;      // clip x = proj.x * x + proj.y * z, clip y = proj.z * y + proj.w * z
in vec3 in_pos;
in vec2 in_st;
in ivec4 in_tri;        // tile corner (x | y << 16), wrap masks (w | h << 16), shade | class << 16, instance
out vec2 st;
#if SHADOWS
out vec3 wpos;
#endif
#if HAZE
out float haze_f;
#endif
flat out ivec4 tri;
void main() {
    vec3 c = cam_from_world * (in_pos - eye);
    st = in_st;
#if HAZE
    // the haze weight per vertex, interpolated across the triangle (classic per-vertex fog): it
    // varies slowly with range, and a per-fragment range costs llvmpipe a tenth of the frame
    haze_f = 256.0 * (1.0 - exp(-max(min(length(in_pos - eye), HAZE_FAR) - HAZE_NEAR, 0.0) / HAZE_M));
#endif
#if SHADOWS
    wpos = in_pos;
#endif
    tri = in_tri;
    // window depth NEAR / z (glClipControl zero-to-one, float depth buffer, test ">"): no far plane,
    // and float precision at every distance
    gl_Position = vec4(proj.x * c.x + proj.y * c.z, proj.z * c.y + proj.w * c.z, NEAR, c.z);
}
"""

_FS = """
#version 330
uniform usampler2D atlas;
uniform uvec3 horizon;
uniform int ambient16;
uniform sampler2D shadow_map;
uniform mat4 sun_from_world;   // world -> shadow map [0,1]^3
uniform float shadow_bias;
in vec2 st;
#if SHADOWS
in vec3 wpos;
#endif
#if HAZE
in float haze_f;
#endif
flat in ivec4 tri;
layout(location = 0) out uvec4 out_rgb;
layout(location = 1) out int out_ids;    // instance + 1 | (class + 1) << 24; 0: sky
void main() {
    out_ids = tri.w;
#if IDS_ONLY
    out_rgb = uvec4(0u);
#else
    int s = int(st.x) & (tri.y & 0xFFFF);
    int q = int(st.y) & (tri.y >> 16);
    uvec3 col = texelFetch(atlas, ivec2((tri.x & 0xFFFF) + s, (tri.x >> 16) + q), 0).rgb;
    int shade = tri.z & 0xFFFF;
#if SHADOWS
    if (shade > ambient16) {
        vec4 sp = sun_from_world * vec4(wpos, 1.0);
        if (sp.x > 0.0 && sp.x < 1.0 && sp.y > 0.0 && sp.y < 1.0
                && texture(shadow_map, sp.xy).r > sp.z + shadow_bias) shade = ambient16;
    }
#endif
    col = (col * uint(shade)) >> 8;
#if HAZE
    uint f = uint(haze_f + 0.5);
    col = (col * (256u - f) + horizon * f) >> 8;
#endif
    out_rgb = uvec4(min(col, uvec3(255u)), 255u);
#endif
}
"""

# the open field and the sky: drawn over the pixels no triangle covered (depth still 1.0)
_VS_BG = """
#version 330
in vec2 in_xy;
void main() { gl_Position = vec4(in_xy, 0.0, 1.0); }  // depth 0: where no triangle was drawn
"""

_FS_BG = """
#version 330
uniform vec4 pix;
uniform isampler2D haze_tab;
uniform uvec3 horizon;
uniform vec3 eye;
uniform vec3 dir_z;          // the world z row of world_from_camera
uniform int ground_id;
uniform int ground_ids;
uniform uvec3 ground_rgb;
uniform vec3 sky_top;
uniform vec3 sky_horizon;
layout(location = 0) out uvec4 out_rgb;
layout(location = 1) out int out_ids;
void main() {
    vec2 c = vec2((gl_FragCoord.x - pix.x) / pix.y, (gl_FragCoord.y - pix.z) / pix.w);
    float norm = sqrt(c.x * c.x + c.y * c.y + 1.0);
    float dz = dir_z.x * c.x + dir_z.y * c.y + dir_z.z;
    if (dz < -1e-6 && ground_id >= 0) {
        float t = (GROUND_Z - eye.z) / dz;
        out_ids = ground_ids;
#if IDS_ONLY
        out_rgb = uvec4(0u);
#else
        uvec3 col = ground_rgb;
#if HAZE
        float d2 = min(t * norm, HAZE_FAR);
        uint f = uint(texelFetch(haze_tab, ivec2(int(d2 * 2.0), 0), 0).r);
        col = (col * (256u - f) + horizon * f) >> 8;
#endif
        out_rgb = uvec4(min(col, uvec3(255u)), 255u);
#endif
    } else {
        out_ids = 0;
#if IDS_ONLY
        out_rgb = uvec4(0u);
#else
        float e = pow(clamp(dz / norm, 0.0, 1.0), 0.6);
        out_rgb = uvec4(uvec3(sky_horizon * (1.0 - e) + sky_top * e), 255u);
#endif
    }
}
"""

_VS_SHADOW = """
#version 330
uniform mat4 sun_from_world;
in vec3 in_pos;
void main() {
    vec4 p = sun_from_world * vec4(in_pos, 1.0);
    gl_Position = vec4(p.xy * 2.0 - 1.0, p.z, 1.0);
}
"""

_FS_SHADOW = """
#version 330
void main() {}
"""


def _defines(src: str, **flags: bool) -> str:
    """The shader with the module's constants and compile-time switches (llvmpipe runs both sides of
    a branch on a uniform, so the options are compiled in, not tested per pixel)."""
    consts = {"NEAR": NEAR, "MAX_DEPTH": MAX_DEPTH, "HAZE_FAR": HAZE_FAR, "HAZE_NEAR": HAZE_NEAR, "HAZE_M": HAZE_M,
              "GROUND_Z": GROUND_Z}
    head, rest = src.split("\n", 2)[1], src.split("\n", 2)[2]
    lines = "".join(f"#define {k} {float(np.float32(v))!r}\n" for k, v in consts.items())
    lines += "".join(f"#define {k.upper()} {int(bool(v))}\n" for k, v in flags.items())
    return head + "\n" + lines + rest


GL_LOWER_LEFT, GL_ZERO_TO_ONE = 0x8CA1, 0x935F
GL_FRAMEBUFFER, GL_RENDERBUFFER, GL_DEPTH_ATTACHMENT, GL_COLOR_ATTACHMENT0 = 0x8D40, 0x8D41, 0x8D00, 0x8CE0
GL_DEPTH_COMPONENT32F, GL_TEXTURE_2D, GL_FRAMEBUFFER_COMPLETE, GL_DEPTH_BUFFER_BIT = 0x8CAC, 0x0DE1, 0x8CD5, 0x100


def _raw_gl():
    """The few GL calls moderngl does not expose (clip control, a float depth buffer), through libGL."""
    import ctypes
    import ctypes.util

    lib = ctypes.CDLL(ctypes.util.find_library("GL") or "libGL.so.1")
    lib.glClearDepth.argtypes = [ctypes.c_double]
    return lib


# --- the GL thread ---------------------------------------------------------------------------------

class _GLThread:
    """The process's GL context and the one thread that uses it."""

    def __init__(self):
        self.pid = os.getpid()
        self.jobs: "queue.Queue[Optional[tuple]]" = queue.Queue()
        self.ctx = None
        self.error: Optional[BaseException] = None
        self.programs: dict[str, Any] = {}
        ready = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(ready,), name="citysim-gl", daemon=True)
        self.thread.start()
        ready.wait()

    def _run(self, ready: threading.Event) -> None:
        try:
            import moderngl

            self.ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
            self.gl = _raw_gl()
            self.gl.glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE)
        except BaseException as exc:  # no moderngl, no EGL, no GL 3.3: reported to whoever asks
            self.error = exc
            ready.set()
            return
        ready.set()
        while True:
            job = self.jobs.get()
            if job is None:
                break
            fn, args, fut = job
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args))
            except BaseException as exc:
                fut.set_exception(exc)
        try:
            self.ctx.release()
        except Exception:
            pass

    def call(self, fn: Callable, *args):
        if self.error is not None:
            raise RuntimeError(f"no OpenGL context: {self.error}") from self.error
        if threading.current_thread() is self.thread:
            return fn(*args)
        fut: cf.Future = cf.Future()
        self.jobs.put((fn, args, fut))
        return fut.result()

    def post(self, fn: Callable, *args) -> None:
        """Run `fn` on the GL thread without waiting (releases from finalizers)."""
        if self.error is None and self.thread.is_alive():
            self.jobs.put((fn, args, cf.Future()))

    def stop(self) -> None:
        if self.thread.is_alive():
            self.jobs.put(None)
            self.thread.join(timeout=5)

    def program(self, name: str, haze: bool = False, ids_only: bool = False, shadows: bool = False):
        key = (name, haze, ids_only, shadows)
        p = self.programs.get(key)
        if p is None:
            src = {"main": (_VS, _FS), "bg": (_VS_BG, _FS_BG), "shadow": (_VS_SHADOW, _FS_SHADOW)}[name]
            flags = dict(haze=haze, ids_only=ids_only, shadows=shadows)
            p = self.programs[key] = self.ctx.program(vertex_shader=_defines(src[0], **flags),
                                                      fragment_shader=_defines(src[1], **flags))
        return p


_GL: Optional[_GLThread] = None
_GL_LOCK = threading.Lock()


def gl() -> _GLThread:
    """The process's GL thread (a new one after a fork: a context does not survive it)."""
    global _GL
    with _GL_LOCK:
        if _GL is None or _GL.pid != os.getpid():
            _GL = _GLThread()
        return _GL


@atexit.register
def _stop_gl() -> None:
    if _GL is not None and _GL.pid == os.getpid():
        _GL.stop()


def unavailable() -> Optional[str]:
    """None when an OpenGL context can be had here, else why not (one line)."""
    try:
        import moderngl  # noqa: F401
    except ImportError as exc:
        return f"moderngl is not installed ({exc})"
    g = gl()
    if g.error is not None:
        return f"no headless EGL OpenGL 3.3 context: {str(g.error).strip().splitlines()[0] if str(g.error).strip() else type(g.error).__name__}"
    return None


def info() -> dict[str, str]:
    """GL_RENDERER / GL_VERSION of the context (e.g. llvmpipe on a CPU-only machine)."""
    g = gl()
    return g.call(lambda: {k: g.ctx.info[k] for k in ("GL_RENDERER", "GL_VERSION", "GL_VENDOR")})


# --- per-city GPU data ------------------------------------------------------------------------------

class _CityGL:
    """A city's vertex buffer (three vertices per triangle, flat per-triangle ints), atlas, tables.

    Triangles are sorted into ground cells (`CHUNK_M`) so that a frame draws only the cells whose
    box meets the view frustum; which cells are drawn never changes a pixel, only the cost.
    """

    def __init__(self, city: City):
        tb = tables(city)
        A = city.tri_attr
        n = len(A)
        V = city.vertices[city.triangles.reshape(-1)].reshape(n, 3, 3).astype(np.float32)
        m = A[:, 0:6].astype(np.float32)
        st = np.empty((n, 3, 2), np.float32)
        st[:, 0, 0], st[:, 0, 1] = m[:, 0], m[:, 3]
        st[:, 1, 0], st[:, 1, 1] = m[:, 0] + m[:, 1], m[:, 3] + m[:, 4]
        st[:, 2, 0], st[:, 2, 1] = m[:, 0] + m[:, 2], m[:, 3] + m[:, 5]
        ti = tb.tab.view(np.int32)[:n]
        W = tb.atlas_w
        corner = ti[:, 6]
        tx, ty = corner % W, corner // W
        tri = np.empty((n, 4), np.int32)
        tri[:, 0] = tx | (ty << 16)
        tri[:, 1] = ti[:, 7]
        tri[:, 2] = tb.shade[:n].astype(np.int32)
        tri[:, 3] = _pack_ids(tb.inst[:n], tb.cls[:n])
        # back faces are culled: a closed volume's triangle is wound to face along its outward normal,
        # and every other triangle is drawn twice, once wound each way, so that one copy faces the camera
        shut = np.asarray(city.closed, bool)
        geo = np.cross(V[:, 1] - V[:, 0], V[:, 2] - V[:, 0])
        turn = shut & (np.einsum("ij,ij->i", geo, A[:, 10:13]) < 0)
        V[turn] = V[turn][:, [0, 2, 1]]
        st[turn] = st[turn][:, [0, 2, 1]]
        both = np.flatnonzero(~shut)
        V = np.concatenate([V, V[both][:, [0, 2, 1]]])
        st = np.concatenate([st, st[both][:, [0, 2, 1]]])
        tri = np.concatenate([tri, tri[both]])
        n = len(V)
        # cells on the ground plane; a triangle belongs to the cell of its centroid, cell boxes
        # are the union of their triangles' boxes
        cen = V.mean(axis=1)
        ext = getattr(city, "extent", None)
        x0 = float(ext[0]) if ext is not None else float(cen[:, 0].min())
        y0 = float(ext[1]) if ext is not None else float(cen[:, 1].min())
        cx = np.floor((cen[:, 0] - x0) / CHUNK_M).astype(np.int64)
        cy = np.floor((cen[:, 1] - y0) / CHUNK_M).astype(np.int64)
        cx -= cx.min()
        cy -= cy.min()
        key = cx * (cy.max() + 1) + cy
        # within a cell, the highest triangles first: seen from above (most views) they hide what
        # lies under them, so the depth test rejects those fragments before they are shaded
        order = np.lexsort((-V[:, :, 2].max(axis=1), key)) if TALL_FIRST else np.argsort(key, kind="stable")
        key = key[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        ends = np.r_[starts[1:], len(key)]
        V, st, tri = V[order], st[order], tri[order]
        lo = np.minimum.reduceat(V.min(axis=1), starts, axis=0)
        hi = np.maximum.reduceat(V.max(axis=1), starts, axis=0)
        self.chunk_first = (starts * 3).astype(np.int64)
        self.chunk_count = ((ends - starts) * 3).astype(np.int64)
        self.chunk_lo, self.chunk_hi = lo.astype(np.float64), hi.astype(np.float64)
        rec = np.empty(n * 3, dtype=[("pos", "<f4", 3), ("st", "<f4", 2), ("tri", "<i4", 4)])
        rec["pos"] = V.reshape(-1, 3)
        rec["st"] = st.reshape(-1, 2)
        rec["tri"] = np.repeat(tri, 3, axis=0)
        self.vertex_bytes = rec.tobytes()
        self.n = n
        self.atlas = np.ascontiguousarray(city.atlas)
        self.haze = np.ascontiguousarray(tb.haze.astype(np.int32)[None, :])
        self.ground_id, self.ground_cls = tb.ground_id, tb.ground_cls
        self.ground_rgb = tuple(int(v) for v in tb.ground_rgb.astype(np.uint16))
        self.ambient16 = int(tb.ambient16)
        self.extent = (float(lo[:, 0].min()), float(lo[:, 1].min()), float(lo[:, 2].min()),
                       float(hi[:, 0].max()), float(hi[:, 1].max()), float(hi[:, 2].max()))
        self.gpu: Optional[dict] = None
        self.shadow: Optional[tuple] = None

    def upload(self, g: _GLThread) -> dict:
        """GPU objects, created on the GL thread on first use."""
        if self.gpu is None:
            ctx = g.ctx
            vbo = ctx.buffer(self.vertex_bytes)
            svao = ctx.vertex_array(g.program("shadow"), [(vbo, "3f 24x", "in_pos")])
            H, W = self.atlas.shape[:2]
            atlas = ctx.texture((W, H), 3, self.atlas.tobytes(), dtype="u1", alignment=1)
            haze = ctx.texture((self.haze.shape[1], 1), 1, self.haze.tobytes(), dtype="i4")
            self.gpu = {"vbo": vbo, "svao": svao, "atlas": atlas, "haze": haze}
            self.vertex_bytes = b""  # the GPU holds them now
        return self.gpu

    def vao(self, g: _GLThread, prog):
        """The vertex array of `prog` (one per program variant) over the city's vertex buffer."""
        gpu = self.upload(g)
        key = ("vao", id(prog))
        if key not in gpu:
            gpu[key] = g.ctx.vertex_array(prog, [(gpu["vbo"], "3f 2f 4i", "in_pos", "in_st", "in_tri")], skip_errors=True)
        return gpu[key]

    def shadow_map(self, g: _GLThread):
        """(texture, sun_from_world 4x4, bias): the city's depth seen from the sun, orthographic."""
        if self.shadow is None:
            ctx = g.ctx
            gpu = self.upload(g)
            sun = SUN.astype(np.float64)
            # sun frame: e3 toward the sun, e1 horizontal
            e1 = np.cross([0.0, 0.0, 1.0], sun)
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(sun, e1)
            B = np.stack([e1, e2, sun])  # rows
            x0, y0, z0, x1, y1, z1 = self.extent
            corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]) @ B.T
            lo, hi = corners.min(axis=0) - 1.0, corners.max(axis=0) + 1.0
            S = np.diag(1.0 / (hi - lo))
            M = np.eye(4)
            M[:3, :3] = S @ B
            M[:3, 3] = -S @ lo
            # map z = height toward the sun: the depth test keeps the highest surface (">"), and a
            # point is in shadow when the stored surface is higher than it
            tex = ctx.depth_texture((SHADOW_RES, SHADOW_RES))
            tex.compare_func = ""
            tex.filter = (ctx.NEAREST, ctx.NEAREST)
            fbo = ctx.framebuffer(depth_attachment=tex)
            fbo.use()
            fbo.clear(depth=0.0)
            ctx.enable(ctx.DEPTH_TEST)
            ctx.depth_func = ">"
            prog = g.program("shadow")
            prog["sun_from_world"].write(M.T.astype("f4").tobytes())
            gpu["svao"].render(mode=ctx.TRIANGLES)
            ctx.depth_func = "<"
            ctx.finish()
            fbo.release()
            texel = float(np.max((hi - lo)[:2]) / SHADOW_RES)
            self.shadow = (tex, M, texel / float(hi[2] - lo[2]))
        return self.shadow

    def release(self) -> None:
        for obj in list((self.gpu or {}).values()) + ([self.shadow[0]] if self.shadow else []):
            try:
                obj.release()
            except Exception:
                pass
        self.gpu, self.shadow = None, None


def _release_later(res: _CityGL) -> None:
    g = _GL
    if g is not None and g.pid == os.getpid():
        g.post(res.release)


def city_gl(city: City) -> _CityGL:
    """The city's raster data, built once and kept on the city (GPU objects go with it)."""
    with _GL_LOCK:
        res = getattr(city, "_raster_gl", None)
        if res is None:
            res = city._raster_gl = _CityGL(city)
            weakref.finalize(city, _release_later, res)
        return res


# --- the renderer ---------------------------------------------------------------------------------

class RasterRenderer:
    """Renders one city with one camera through OpenGL; the same frames as `render.Renderer`.

    `nthreads` > 0 sets llvmpipe's rasteriser threads (LP_NUM_THREADS) when it is the first to
    create this process's context; 0 leaves Mesa's default (all cores).
    """

    kind = "raster"

    def __init__(self, city: City, intrinsics: Optional[Intrinsics] = None, nthreads: int = 0, haze: bool = True,
                 shadows: bool = False):
        if nthreads > 0 and _GL is None:
            os.environ.setdefault("LP_NUM_THREADS", str(int(nthreads)))
        self.city = city
        self.intr = intrinsics or Intrinsics()
        self.nthreads = int(nthreads)
        self.haze = haze
        self.shadows = shadows
        self.res = city_gl(city)
        self.g = gl()
        why = unavailable()
        if why:
            raise RuntimeError(why)
        # the ray caster's camera rays (the shaders compute the same per pixel centre)
        i = self.intr
        v, u = np.mgrid[0:i.height, 0:i.width]
        cam = np.stack([(u + 0.5 - i.cx) / i.fx, (v + 0.5 - i.cy) / i.fy, np.ones(u.shape)], -1) \
            .reshape(-1, 3).astype(np.float32)
        self.cam_rays = cam
        self.ray_norm = np.linalg.norm(cam, axis=1).astype(np.float32)
        self.fbo = None
        self.g.call(self._setup)
        weakref.finalize(self, self.g.post, _release_all, self._own, self._gl_names)

    def _setup(self) -> None:
        ctx = self.g.ctx
        i = self.intr
        W, H = i.width, i.height
        self._rgb = ctx.texture((W, H), 4, dtype="u1")
        self._ids = ctx.texture((W, H), 1, dtype="i4")
        self.fbo, self._gl_names = _float_depth_framebuffer(self.g, [self._rgb, self._ids], W, H)
        quad = np.array([-1, -1, 3, -1, -1, 3], np.float32)
        self._bg_vbo = ctx.buffer(quad.tobytes())
        self._bg_vaos: dict = {}
        self._own = [self._rgb, self._ids, self._bg_vbo]

    # --- frames ---------------------------------------------------------------------------------

    def _visible_chunks(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """First vertex and vertex count of each cell whose box meets the view frustum."""
        r = self.res
        i = self.intr
        R = pose.rotation()
        lo, hi = r.chunk_lo, r.chunk_hi
        c = (lo + hi) / 2.0
        h = (hi - lo) / 2.0
        # planes through the eye bounding the view, normals pointing inward (camera frame)
        x0, x1 = (0.0 - i.cx) / i.fx, (i.width - i.cx) / i.fx
        y0, y1 = (0.0 - i.cy) / i.fy, (i.height - i.cy) / i.fy
        planes = np.array([[1.0, 0.0, -x0], [-1.0, 0.0, x1], [0.0, 1.0, -y0], [0.0, -1.0, y1], [0.0, 0.0, 1.0]])
        n = planes @ R.T  # world-frame normals (rows)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        d = (c - pose.position) @ n.T  # (chunks, planes) signed distance of the box centre
        rad = np.abs(h) @ np.abs(n).T  # the box's support radius along each normal
        keep = np.flatnonzero(np.all(d + rad + 1e-3 >= 0.0, axis=1))
        # nearest first, so that the depth test rejects more of the far fragments before shading
        # (the order decides only between surfaces at exactly the same depth, the same way every time)
        gap = np.maximum(0.0, np.maximum(lo[keep] - pose.position, pose.position - hi[keep]))
        keep = keep[np.argsort(np.einsum("ij,ij->i", gap, gap), kind="stable")]
        return r.chunk_first[keep], r.chunk_count[keep]

    def _draw(self, pose: Pose, ids_only: bool) -> None:
        """Runs on the GL thread: the frame into the framebuffer."""
        g, ctx, r = self.g, self.g.ctx, self.res
        gpu = r.upload(g)
        i = self.intr
        W, H = i.width, i.height
        R = pose.rotation()
        eye = tuple(float(v) for v in pose.position.astype(np.float32))
        shadows = bool(self.shadows) and not ids_only
        flags = dict(haze=bool(self.haze) and not ids_only, ids_only=ids_only, shadows=shadows)
        prog = g.program("main", **flags)
        u = _Uniforms(prog)
        u["eye"] = eye
        u.write("cam_from_world", R.astype("f4").tobytes())  # column-major read of R's rows: R^T
        u["proj"] = (2 * i.fx / W, 2 * i.cx / W - 1.0, 2 * i.fy / H, 2 * i.cy / H - 1.0)
        u["horizon"] = tuple(int(v) for v in HORIZON16)
        u["ambient16"] = r.ambient16
        gpu["atlas"].use(0)
        gpu["haze"].use(1)
        pix = (float(i.cx), float(i.fx), float(i.cy), float(i.fy))
        u["atlas"] = 0
        if shadows:
            tex, M, bias = r.shadow_map(g)
            tex.use(3)
            u["shadow_map"] = 3
            u.write("sun_from_world", M.T.astype("f4").tobytes())
            u["shadow_bias"] = float(bias * 1.5)
        self.fbo.depth_mask = True
        self.fbo.use()
        ctx.viewport = (0, 0, W, H)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.enable(ctx.CULL_FACE)
        ctx.front_face = FRONT_FACE
        ctx.depth_func = ">"
        g.gl.glClearDepth(0.0)  # only the depth: the background pass writes every pixel no triangle did
        g.gl.glClear(GL_DEPTH_BUFFER_BIT)
        vao = r.vao(g, prog)
        for a, b in self._runs(*self._visible_chunks(pose)):
            vao.render(mode=ctx.TRIANGLES, vertices=int(b), first=int(a))
        bg = g.program("bg", **flags)
        u = _Uniforms(bg)
        u["horizon"] = tuple(int(v) for v in HORIZON16)
        u["eye"] = eye
        u["dir_z"] = tuple(float(v) for v in R[2].astype(np.float32))
        u["ground_id"] = r.ground_id
        u["ground_ids"] = _pack_ids(r.ground_id, r.ground_cls)
        u["ground_rgb"] = r.ground_rgb
        u["sky_top"] = tuple(float(v) for v in SKY_TOP)
        u["sky_horizon"] = tuple(float(v) for v in SKY_HORIZON)
        u["pix"] = pix
        u["haze_tab"] = 1
        ctx.depth_func = ">="  # the background's depth is 0: it passes only where nothing was drawn
        ctx.disable(ctx.CULL_FACE)
        self._bg_vao(bg).render(mode=ctx.TRIANGLES, vertices=3)

    def _bg_vao(self, prog):
        key = id(prog)
        if key not in self._bg_vaos:
            self._bg_vaos[key] = self.g.ctx.vertex_array(prog, [(self._bg_vbo, "2f", "in_xy")])
            self._own.append(self._bg_vaos[key])
        return self._bg_vaos[key]

    @staticmethod
    def _runs(first: np.ndarray, count: np.ndarray):
        """Merge adjacent cells into one draw call each."""
        if len(first) == 0:
            return []
        end = first + count
        brk = np.flatnonzero(first[1:] != end[:-1]) + 1
        s = np.r_[0, brk]
        e = np.r_[brk, len(first)]
        return list(zip(first[s], end[e - 1] - first[s]))

    def _read(self, ids_only: bool) -> tuple:
        """Runs on the GL thread: (rgb+class, instance, window depth) of the last frame."""
        i = self.intr
        W, H = i.width, i.height
        inst = np.empty((H, W), np.int32)
        self.fbo.read_into(inst, components=1, attachment=1, dtype="i4")
        if ids_only:
            return None, inst, None
        rgb = np.empty((H, W, 3), np.uint8)
        self.fbo.read_into(rgb, components=3, attachment=0, dtype="u1", alignment=1)
        d = np.empty((H, W), np.float32)
        self.fbo.read_into(d, components=1, attachment=-1, dtype="f4")
        return rgb, inst, d

    def _frame(self, pose: Pose, ids_only: bool):
        self._draw(pose, ids_only)
        return self._read(ids_only)

    def render(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(rgb HxWx3 uint8, planar depth HxW float32 clipped at 100 m, instance HxW int32, semantic HxW int32)."""
        rgb, ids, d = self.g.call(self._frame, pose, False)
        inst, sem = _unpack_ids(ids)
        # the depth buffer holds NEAR / z: linearised here; 0 (nothing drawn) becomes inf, then 100 m
        with np.errstate(divide="ignore"):
            depth = np.divide(np.float32(NEAR), d, out=d)
        r = self.res
        if r.ground_id >= 0:
            g = np.flatnonzero(inst.reshape(-1) == r.ground_id)
            if len(g):
                # the open field: the ray's planar depth to the plane z = GROUND_Z, as the ray caster computes it
                R = pose.rotation().astype(np.float32)
                cr = self.cam_rays
                dz = cr[g, 0] * R[2, 0] + cr[g, 1] * R[2, 1] + R[2, 2]  # no BLAS call (its idle workers spin)
                depth.reshape(-1)[g] = (np.float32(GROUND_Z) - np.float32(pose.position[2])) / dz
        np.minimum(depth, np.float32(MAX_DEPTH), out=depth)
        return rgb, depth, inst, sem

    def instance(self, pose: Pose) -> np.ndarray:
        """The instance image alone (what the oracle needs)."""
        return _unpack_ids(self.g.call(self._frame, pose, True)[1], classes=False)[0]

    def count_visible(self, pose: Pose, object_id: int) -> int:
        """Pixels of `object_id` that are the first surface seen (so seen and unoccluded)."""
        return int(np.count_nonzero(self.instance(pose) == int(object_id)))


class _Uniforms:
    """Sets a program's uniforms by name, skipping those its variant compiled away."""

    def __init__(self, prog):
        self.prog = prog

    def __setitem__(self, name: str, value) -> None:
        try:
            m = self.prog[name]
        except KeyError:
            return
        m.value = value

    def write(self, name: str, data: bytes) -> None:
        try:
            m = self.prog[name]
        except KeyError:
            return
        m.write(data)


ID_BITS = 24  # instance ids below 2^24 - 1 share an int32 with the class id


def _pack_ids(inst, cls):
    """instance + 1 | (class + 1) << 24: one integer target for both ids; 0 is the sky (-1, -1)."""
    inst, cls = np.asarray(inst, np.int64), np.asarray(cls, np.int64)
    if np.any(inst + 1 >= 1 << ID_BITS) or np.any(cls + 1 >= 1 << (31 - ID_BITS)) or np.any(inst < -1) or np.any(cls < -1):
        raise ValueError("instance ids must lie in -1 .. 2^24 - 2 and class ids in -1 .. 126")
    out = (inst + 1) | ((cls + 1) << ID_BITS)
    return out.astype(np.int32) if out.ndim else int(out)


def _unpack_ids(ids: np.ndarray, classes: bool = True):
    inst = ids & ((1 << ID_BITS) - 1)
    inst -= 1
    if not classes:
        return inst, None
    sem = np.right_shift(ids, ID_BITS, out=ids)  # the packed buffer is not needed any more
    sem -= 1
    return inst, sem


def _release_all(objs, names=None) -> None:
    for o in objs:
        try:
            if o is not None:
                o.release()
        except Exception:
            pass
    if names:
        import ctypes

        lib = gl().gl
        fb, rb = (ctypes.c_uint * 1)(names[0]), (ctypes.c_uint * 1)(names[1])
        lib.glDeleteFramebuffers(1, fb)
        lib.glDeleteRenderbuffers(1, rb)


def _float_depth_framebuffer(g: _GLThread, colors: list, W: int, H: int):
    """A framebuffer over `colors` with a 32-bit float depth buffer (moderngl's depth textures are
    24-bit fixed point), made with raw GL calls and handed to moderngl. Returns it and its GL names."""
    import ctypes

    lib = g.gl
    rb, fb = ctypes.c_uint(), ctypes.c_uint()
    lib.glGenRenderbuffers(1, ctypes.byref(rb))
    lib.glBindRenderbuffer(GL_RENDERBUFFER, rb)
    lib.glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, W, H)
    lib.glGenFramebuffers(1, ctypes.byref(fb))
    lib.glBindFramebuffer(GL_FRAMEBUFFER, fb)
    for k, t in enumerate(colors):
        lib.glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0 + k, GL_TEXTURE_2D, t.glo, 0)
    lib.glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb)
    bufs = (ctypes.c_uint * len(colors))(*[GL_COLOR_ATTACHMENT0 + k for k in range(len(colors))])
    lib.glDrawBuffers(len(colors), bufs)
    status = lib.glCheckFramebufferStatus(GL_FRAMEBUFFER)
    if status != GL_FRAMEBUFFER_COMPLETE:
        raise RuntimeError(f"incomplete framebuffer (status {status:#x})")
    return g.ctx.detect_framebuffer(fb.value), (fb.value, rb.value)


RENDERERS = ("raster", "raycast")


def make_renderer(kind: str, city: City, intrinsics: Optional[Intrinsics] = None, nthreads: int = 0,
                  haze: bool = True, shadows: bool = False):
    """`raycast` (Open3D, `render.Renderer`) or `raster` (OpenGL, `RasterRenderer`)."""
    if kind == "raster":
        return RasterRenderer(city, intrinsics, nthreads=nthreads, haze=haze, shadows=shadows)
    if kind == "raycast":
        return Renderer(city, intrinsics, nthreads=nthreads, haze=haze, shadows=shadows)
    raise ValueError(f"unknown citysim renderer {kind!r}; valid: raycast, raster")


# --- equivalence with the ray caster ------------------------------------------------------------

def random_poses(city: City, n: int, seed: int = 0, clearance: float = 0.5) -> list[Pose]:
    """`n` poses drawn uniformly over the scene's flight volume (clear of surfaces by `clearance`, and
    outside every closed object, as the simulator's poses are), yaw uniform, pitch uniform in [-90, 0] degrees."""
    s = city.scene
    rng = np.random.default_rng(seed)
    out: list[Pose] = []
    while len(out) < n:
        p = np.array([rng.uniform(s.x_min, s.x_max), rng.uniform(s.y_min, s.y_max), rng.uniform(max(s.z_min, 1.0), s.z_max)])
        yaw, pitch = float(rng.uniform(-180.0, 180.0)), float(rng.uniform(-90.0, 0.0))
        if city.point_clear(p[None], clearance)[0] and not city.inside(p[None], roofs=True)[0]:
            out.append(Pose(float(p[0]), float(p[1]), float(p[2]), yaw, pitch))
    return out


def compare(a: tuple, b: tuple, min_pixels: int = 50) -> dict[str, float]:
    """Agreement of two frames (rgb, depth, instance, semantic): counts to sum over poses.

    `vis_pairs` are the objects either frame sees at all; `vis_agree` those on which both give
    the oracle's judgement (>= `min_pixels` pixels) alike."""
    (ra, da, ia, sa), (rb, db, ib, sb) = a, b
    ids = np.union1d(np.unique(ia), np.unique(ib))
    ids = ids[ids >= 0]
    ca = np.bincount(ia[ia >= 0].ravel(), minlength=int(ids.max(initial=0)) + 1)
    cb = np.bincount(ib[ib >= 0].ravel(), minlength=int(ids.max(initial=0)) + 1)
    return {"pixels": ia.size, "inst_equal": int(np.count_nonzero(ia == ib)), "sem_equal": int(np.count_nonzero(sa == sb)),
            "depth_1cm": int(np.count_nonzero(np.abs(da - db) <= 0.01)),
            "rgb_abs_sum": float(np.abs(ra.astype(np.int16) - rb.astype(np.int16)).sum()), "rgb_values": ra.size,
            "vis_pairs": len(ids), "vis_agree": int(np.count_nonzero((ca[ids] >= min_pixels) == (cb[ids] >= min_pixels)))}


def summarise(counts: list[dict]) -> dict[str, float]:
    """Percentages (and the RGB mean absolute difference, 0-255) over summed `compare` counts."""
    tot = {k: sum(c[k] for c in counts) for k in counts[0]}
    return {"inst_equal_pct": 100.0 * tot["inst_equal"] / tot["pixels"], "sem_equal_pct": 100.0 * tot["sem_equal"] / tot["pixels"],
            "depth_1cm_pct": 100.0 * tot["depth_1cm"] / tot["pixels"], "rgb_mad": tot["rgb_abs_sum"] / tot["rgb_values"],
            "visibility_agree_pct": 100.0 * tot["vis_agree"] / max(tot["vis_pairs"], 1), "visibility_pairs": tot["vis_pairs"],
            "frames": len(counts)}
