"""Pictures of a MuJoCo replay, rendered headless: PNG frames, an MP4 and a GIF. ROS-free.

A frame shows the simulated robot and, when a plan is given, the plan's robot at the same time
(``plan.at(t)``, :meth:`Plan.at <ciscvx_core.plan.Plan.at>`) as a translucent ghost: the
geometry of a second ``MjData`` of the same model, added to the scene with
``mujoco.mjv_addGeoms``, tinted (alpha 0.3, no shadow) and set 2 cm back along the camera's rays,
so that where plan and simulation agree the opaque robot keeps its own colours. The camera
follows the root horizontally (its lookat is the root subtree's centre of mass in x and y, at a
fixed height, so that a hop is seen as a hop); untextured floor planes carry a checker of
scene-only tiles (a camera that moves with the robot needs a ground that shows the motion); every
pixel the scene does not cover (read from the depth buffer of the same pass) gets a sky: a
gradient from a pale horizon to a blue zenith over each pixel's ray elevation (a model with its
own skybox keeps it). A render-only copy of the model carries the rest: a brighter headlight, a
slanted directional key light that alone casts shadows, fog in the horizon's colour from 15 m to
40 m, and an offscreen buffer twice the frame's size.

The earlier frames had a black sky (the MJCFs have no skybox) and two kinds of stray lines:

* a dark line along the horizon: MSAA blends an edge with the cleared black background, and the
  resolved pixel cannot be told from a dark one. Frames are rendered at twice their size
  without MSAA, composited over the sky per sample, and averaged 2 × 2;
* dotted lines on the floor: shadow-map artefacts of the model's straight-down light. Only the
  key light casts shadows, its shadow box spans 8 m either side of the robot, and the ground
  (planes, height fields) casts none.

MuJoCo picks its GL backend when it is first imported in the process: a process that renders sets
``MUJOCO_GL=egl`` (or ``osmesa``) before anything imports ``mujoco`` (the tracker node and the
demo do). Every failure of :class:`FrameRecorder` is reported through ``warn`` and never raised.
"""
import copy
import math
import os

import mujoco
import numpy as np

DEFAULT_WIDTH, DEFAULT_HEIGHT = 640, 480
#: RGBA of the plan's ghost (a light blue at alpha 0.3).
GHOST_RGBA = (0.3, 0.55, 1.0, 0.3)
#: How far the ghost sits behind the robot along the camera's rays, m (less than a limb's radius).
GHOST_PUSH = 0.02
SKY_ZENITH = np.array([0.30, 0.50, 0.78])
SKY_HORIZON = np.array([0.80, 0.87, 0.95])
VIDEO_FORMATS = ('mp4', 'gif')


def _vec(x):
    return np.asarray(x, dtype=float)


class ReplayRenderer:
    """One headless OpenGL context and scene for ``model``; :meth:`render` gives a frame.

    Args:
        model: the ``MjModel`` of the replay (not modified: a copy carries the render settings).
        width, height: frame size, px.
        plan: a core :class:`~ciscvx_core.plan.Plan` of that model, drawn as a ghost at the
            data's time (None: no ghost).
        ghost_rgba: (4,) colour of the ghost.
        azimuth, elevation: camera angles, degrees (90, −10: looking along +y, +x to the right).
        distance: camera distance, m (None: 4 × the robot's radius, at least 1.5 m).
        floor_tile: edge of the floor's checker tiles, m (0: no checker).
        overlay: write the simulated time (and the ghost's legend) in the top-left corner.
        supersample: render at this multiple of the frame size and average (1: the model's
            MSAA instead, with its dark edges against the sky).
    """

    def __init__(self, model, width=DEFAULT_WIDTH, height=DEFAULT_HEIGHT, plan=None,
                 ghost_rgba=GHOST_RGBA, azimuth=90.0, elevation=-10.0, distance=None,
                 floor_tile=0.5, overlay=True, supersample=2):
        self.width, self.height = int(width), int(height)
        self.ss = max(1, int(supersample))
        W, H = self.width * self.ss, self.height * self.ss
        self.plan = plan
        self.ghost_rgba = np.asarray(ghost_rgba, dtype=np.float32)
        self.floor_tile = float(floor_tile)
        self.overlay = bool(overlay)
        m = copy.deepcopy(model)
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, W)
        m.vis.global_.offheight = max(m.vis.global_.offheight, H)
        if self.ss > 1:
            # our own supersampling instead of MSAA: a multisampled edge against the cleared
            # (black) background cannot be told apart from a dark pixel once resolved (the dark
            # line along the horizon), a supersampled one is composited over the sky per sample
            m.vis.quality.offsamples = 0
        m.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
        m.vis.headlight.diffuse[:] = (0.45, 0.45, 0.45)
        m.vis.headlight.specular[:] = (0.1, 0.1, 0.1)
        m.vis.quality.shadowsize = 2048
        extent = max(float(m.stat.extent), 1e-6)
        # the key light's shadow box: 8 m either side of the robot (a smaller one left a
        # speckle of false shadow on the near floor)
        m.vis.map.shadowclip = 8.0 / extent
        m.vis.map.haze = 0.0
        # fog from 15 m to 40 m, in the sky's horizon colour: the far floor fades into the sky
        m.vis.map.fogstart, m.vis.map.fogend = 15.0 / extent, 40.0 / extent
        m.vis.rgba.fog[:] = (*SKY_HORIZON, 1.0)
        self.model = m
        self.root_body = self._root_body()
        self.dynamic = np.flatnonzero(m.geom_bodyid != 0)
        # untextured world planes get the checker; a model with its own skybox keeps it
        self.floors = [int(g) for g in np.flatnonzero(m.geom_bodyid == 0)
                       if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
                       and m.geom_matid[g] < 0]
        self.has_skybox = bool(np.any(m.tex_type == mujoco.mjtTexture.mjTEXTURE_SKYBOX))
        self.ground = {int(g) for g in np.flatnonzero(m.geom_bodyid == 0)
                       if m.geom_type[g] in (mujoco.mjtGeom.mjGEOM_PLANE,
                                             mujoco.mjtGeom.mjGEOM_HFIELD,
                                             mujoco.mjtGeom.mjGEOM_MESH)}
        self.gl = None
        self.context = None
        try:
            self.gl = mujoco.GLContext(W, H)
            self.gl.make_current()
            font = (mujoco.mjtFontScale.mjFONTSCALE_300 if self.ss >= 2
                    else mujoco.mjtFontScale.mjFONTSCALE_150)
            self.context = mujoco.MjrContext(m, font)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
            self.context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZERONEAR
        except Exception:
            self.close()
            raise
        self.scene = mujoco.MjvScene(m, maxgeom=max(2000, 4 * m.ngeom + 1000))
        self.scene.flags[mujoco.mjtRndFlag.mjRND_HAZE] = False
        self.scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = True
        self.option = mujoco.MjvOption()
        self.ghost_option = mujoco.MjvOption()
        self.ghost_option.sitegroup[:] = 0
        self.ghost_option.tendongroup[:] = 0
        self.perturb = mujoco.MjvPerturb()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = float(azimuth), float(elevation)
        self.distance = distance
        self.lookat_z = None
        self.rect = mujoco.MjrRect(0, 0, W, H)
        self.rgb = np.empty((H, W, 3), dtype=np.uint8)
        self.depth = np.empty((H, W), dtype=np.float32)
        self.sky = self._sky(W, H)
        self.ghost_data = mujoco.MjData(m) if plan is not None else None
        self.render_data = mujoco.MjData(m)

    # ---------------------------------------------------------------- set-up helpers
    def _root_body(self):
        """The first body under the world that has a joint (the replay's root), else 1 or 0."""
        m = self.model
        for b in range(1, m.nbody):
            if m.body_parentid[b] == 0 and m.body_jntnum[b] > 0:
                return b
        return 1 if m.nbody > 1 else 0

    def _sky(self, W, H):
        """(H, W, 3) uint8 sky behind the scene, bottom row first (as GL reads pixels): the
        gradient over each pixel's ray elevation."""
        m, cam = self.model, self.camera
        f = 0.5 * H / math.tan(math.radians(m.vis.global_.fovy) / 2.0)
        u = (np.arange(W) + 0.5 - 0.5 * W) / f
        v = (0.5 * H - np.arange(H) - 0.5) / f
        az, el = math.radians(cam.azimuth), math.radians(cam.elevation)
        fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        right = np.array([math.sin(az), -math.cos(az), 0.0])
        up = np.cross(right, fwd)
        ray = (fwd[None, None, :] + u[None, :, None] * right[None, None, :]
               + v[:, None, None] * up[None, None, :])
        sin_el = ray[..., 2] / np.linalg.norm(ray, axis=-1)
        w = np.sqrt(np.clip(sin_el, 0.0, 1.0))[..., None]
        sky = np.round(255.0 * ((1.0 - w) * SKY_HORIZON + w * SKY_ZENITH)).astype(np.uint8)
        return np.ascontiguousarray(np.flipud(sky))   # bottom-up, as GL reads pixels

    def _aim(self, data):
        """Point the camera at the root subtree's centre of mass (x, y), at a fixed height."""
        m = self.model
        com = np.array(data.subtree_com[self.root_body], dtype=float)
        if self.lookat_z is None:
            dyn = self.dynamic
            if dyn.size:
                r = np.linalg.norm(data.geom_xpos[dyn] - com, axis=1) + m.geom_rbound[dyn]
                radius = float(np.max(r))
            else:
                radius = 0.5
            self.lookat_z = float(com[2])
            if self.distance is None:
                self.distance = max(1.5, 4.0 * radius)
        self.camera.lookat[:] = (com[0], com[1], self.lookat_z)
        self.camera.distance = float(self.distance)

    def _add(self, gtype, size, pos, mat, rgba, castshadow=False):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, gtype, _vec(size), _vec(pos), _vec(mat).reshape(-1),
                            np.asarray(rgba, dtype=np.float32))
        g.castshadow = castshadow
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1

    def _checker(self):
        """Dark tiles of ``floor_tile`` m on every horizontal world plane near the camera."""
        if self.floor_tile <= 0:
            return
        m, s = self.model, self.floor_tile
        cx, cy = self.camera.lookat[0], self.camera.lookat[1]
        for g in self.floors:
            R = self.render_data.geom_xmat[g].reshape(3, 3)
            if R[2, 2] < 0.999:
                continue
            z = float(self.render_data.geom_xpos[g][2])
            half = m.geom_size[g][:2]
            lo_x, hi_x = cx - 6.0, cx + 6.0
            lo_y, hi_y = cy - 2.0, cy + 6.0
            if half[0] > 0:
                lo_x, hi_x = max(lo_x, -half[0]), min(hi_x, half[0])
            if half[1] > 0:
                lo_y, hi_y = max(lo_y, -half[1]), min(hi_y, half[1])
            rgba = np.array(m.geom_rgba[g], dtype=np.float32)
            rgba[:3] *= 0.82
            for i in range(int(math.floor(lo_x / s)), int(math.ceil(hi_x / s))):
                for j in range(int(math.floor(lo_y / s)), int(math.ceil(hi_y / s))):
                    if (i + j) % 2:
                        continue
                    self._add(mujoco.mjtGeom.mjGEOM_BOX, (0.5 * s, 0.5 * s, 0.0005),
                              ((i + 0.5) * s, (j + 0.5) * s, z), np.eye(3), rgba)

    def _key_light(self):
        """A directional key light from the camera's side, above: it casts the shadows."""
        scn = self.scene
        for k in range(scn.nlight):
            scn.lights[k].castshadow = False
        if scn.nlight >= len(scn.lights):
            return
        light = scn.lights[scn.nlight]
        az = math.radians(self.camera.azimuth - 50.0)
        d = np.array([math.cos(az), math.sin(az), -1.5])
        light.dir[:] = d / np.linalg.norm(d)
        light.pos[:] = np.array(self.camera.lookat) - 1.0 * light.dir
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.castshadow = True
        light.headlight = False
        light.diffuse[:] = (0.55, 0.55, 0.52)
        light.ambient[:] = (0.0, 0.0, 0.0)
        light.specular[:] = (0.25, 0.25, 0.25)
        light.attenuation[:] = (1.0, 0.0, 0.0)
        light.cutoff, light.exponent = 90.0, 0.0
        light.id = -1
        scn.nlight += 1

    def _ground_casts_no_shadow(self):
        """The world's planes, height fields and meshes (terrain) receive shadows but cast none
        (a surface that shadows itself through a finite shadow map shows acne)."""
        scn, ground = self.scene, self.ground
        for k in range(scn.ngeom):
            g = scn.geoms[k]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in ground:
                g.castshadow = False

    def _ghost(self, qpos):
        m, d, scn = self.model, self.ghost_data, self.scene
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        n0 = scn.ngeom
        mujoco.mjv_addGeoms(m, d, self.ghost_option, self.perturb,
                            mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
        eye = np.array(scn.camera[0].pos, dtype=float)
        for k in range(n0, scn.ngeom):
            g = scn.geoms[k]
            # 2 cm further from the eye along its ray (the same place in the picture): where
            # plan and simulation agree, the opaque robot hides the ghost and keeps its colour
            ray = np.array(g.pos, dtype=float) - eye
            g.pos[:] = g.pos + GHOST_PUSH * ray / max(np.linalg.norm(ray), 1e-9)
            g.rgba[:] = self.ghost_rgba
            g.transparent = 1
            g.castshadow = False
            g.reflectance = 0.0
            g.matid = -1
            g.texid = -1

    # ---------------------------------------------------------------- rendering
    def ghost_qpos(self, data):
        """The plan's qpos (nq,) at ``data.time`` (None without a plan)."""
        if self.plan is None:
            return None
        return np.asarray(self.plan.at(float(data.time))[0], dtype=float)

    def render(self, data, ghost_qpos=None):
        """(H, W, 3) uint8 frame of ``data`` (positions and time are read; ``data`` itself is
        not changed); the ghost at ``ghost_qpos`` (nq,) or, when None, at the plan's state at
        ``data.time``."""
        m, rd = self.model, self.render_data
        rd.qpos[:] = data.qpos
        rd.qvel[:] = data.qvel
        rd.time = data.time
        if m.nmocap:
            rd.mocap_pos[:] = data.mocap_pos
            rd.mocap_quat[:] = data.mocap_quat
        mujoco.mj_kinematics(m, rd)
        mujoco.mj_comPos(m, rd)
        self._aim(rd)
        self.gl.make_current()
        mujoco.mjv_updateScene(m, rd, self.option, self.perturb, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        self._key_light()
        self._ground_casts_no_shadow()
        self._checker()
        q = ghost_qpos if ghost_qpos is not None else self.ghost_qpos(data)
        if q is not None and self.ghost_data is None:
            self.ghost_data = mujoco.MjData(m)
        if q is not None:
            self._ghost(q)
        mujoco.mjr_render(self.rect, self.scene, self.context)
        mujoco.mjr_readPixels(self.rgb, self.depth, self.rect, self.context)
        if not self.has_skybox:
            empty = self.depth >= 1.0     # (bottom-up, as GL reads) pixels the scene left
            self.rgb[empty] = self.sky[empty]
        if self.overlay:
            text = f't = {float(data.time):.2f} s' + ('\nghost: plan' if q is not None else '')
            mujoco.mjr_drawPixels(self.rgb.reshape(-1), None, self.rect, self.context)
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                               self.rect, text, '', self.context)
            mujoco.mjr_readPixels(self.rgb, None, self.rect, self.context)
        img = self.rgb
        if self.ss > 1:
            k = self.ss
            img = img.reshape(self.height, k, self.width, k, 3).mean(axis=(1, 3))
            img = np.round(img).astype(np.uint8)
        return np.flipud(img).copy()

    def close(self):
        """Free the OpenGL context (idempotent)."""
        if self.context is not None:
            self.context.free()
            self.context = None
        if self.gl is not None:
            self.gl.free()
            self.gl = None


def _half(img):
    """(H/2, W/2, 3) uint8: 2 × 2 mean of an (H, W, 3) frame (the GIF's size)."""
    h, w = (img.shape[0] // 2) * 2, (img.shape[1] // 2) * 2
    x = img[:h, :w].astype(np.uint16)
    return ((x[0::2, 0::2] + x[1::2, 0::2] + x[0::2, 1::2] + x[1::2, 1::2] + 2) // 4).astype(
        np.uint8)


class FrameRecorder:
    """PNG frames, an MP4 and a GIF of a replay (see :class:`ReplayRenderer` for the picture).

    ``capture(data, step_index)`` renders a ``width`` × ``height`` frame every ``every`` steps,
    writes it into ``out_dir`` (``frame_00000.png``, ...) and streams it into ``replay.mp4``
    (H.264 through ``imageio-ffmpeg``); ``finish()`` writes ``replay.gif`` (frames at half size
    when the frame is 640 px wide or more) and returns the video's path (the MP4, else the GIF).
    ``videos`` maps each written format to its path. With a ``plan``, the plan's robot at the
    data's time is drawn as a ghost. Every failure is reported through ``warn(text)`` and never
    raised: a rendering failure switches recording off, a video that cannot be written is
    skipped.

    Args (beyond :class:`ReplayRenderer`'s): out_dir; every: steps between frames;
    fps: video frame rate, Hz; warn: callable(str) (None: silent); formats: the videos to write,
    a subset of ``VIDEO_FORMATS``; png: write the PNG frames.
    """

    def __init__(self, model, out_dir, width=DEFAULT_WIDTH, height=DEFAULT_HEIGHT, every=1,
                 fps=30.0, warn=None, *, plan=None, formats=VIDEO_FORMATS, png=True, **view):
        self.out_dir, self.every, self.fps = out_dir, max(1, int(every)), float(fps)
        self.warn = warn or (lambda text: None)
        self.formats = tuple(f for f in formats if f in VIDEO_FORMATS)
        self.png = bool(png)
        self.frames, self.paths = [], []    # GIF frames; PNG paths
        self.n_frames = 0
        self.video = ''
        self.videos = {}
        self.renderer = None
        self._mp4 = None
        try:
            os.makedirs(out_dir, exist_ok=True)
            self.renderer = ReplayRenderer(model, width, height, plan=plan, **view)
        except Exception as exc:
            self._fail(f'rendering disabled: {exc!r} (set MUJOCO_GL=egl before mujoco is '
                       'imported and install libegl1/libgl1-mesa-dri)')

    def _fail(self, message):
        self.warn(message)
        self.close()

    def _mp4_send(self, img):
        if 'mp4' not in self.formats or self._mp4 is False:
            return
        try:
            if self._mp4 is None:
                import imageio_ffmpeg
                h, w = (img.shape[0] // 2) * 2, (img.shape[1] // 2) * 2
                self._mp4_size = (h, w)
                self._mp4 = imageio_ffmpeg.write_frames(
                    os.path.join(self.out_dir, 'replay.mp4'), (w, h), fps=self.fps,
                    codec='libx264', quality=7, macro_block_size=2)
                self._mp4.send(None)
            h, w = self._mp4_size
            self._mp4.send(np.ascontiguousarray(img[:h, :w]))
        except Exception as exc:
            self.warn(f'no MP4 written: {exc!r}')
            self._close_mp4(keep=False)

    def _close_mp4(self, keep=True):
        if not self._mp4:
            return
        path = os.path.join(self.out_dir, 'replay.mp4')
        try:
            self._mp4.close()
        except Exception as exc:
            self.warn(f'no MP4 written: {exc!r}')
            keep = False
        self._mp4 = False
        if keep and os.path.isfile(path):
            self.videos['mp4'] = path
        elif os.path.exists(path):
            os.remove(path)

    def capture(self, data, step_index):
        """Render and record a frame of ``data`` when ``step_index`` is a multiple of
        ``every``."""
        if self.renderer is None or step_index % self.every:
            return
        try:
            img = self.renderer.render(data)
            if self.png:
                import imageio.v2 as iio
                path = os.path.join(self.out_dir, f'frame_{self.n_frames:05d}.png')
                iio.imwrite(path, img)
                self.paths.append(path)
            self.n_frames += 1
        except Exception as exc:
            self._fail(f'rendering stopped: {exc!r}')
            return
        self._mp4_send(img)
        if 'gif' in self.formats:
            self.frames.append(_half(img) if img.shape[1] >= 640 else img)

    def finish(self):
        """Close the MP4, write the GIF; returns the video's path (MP4, else GIF, else '')."""
        self.close()
        self._close_mp4()
        if self.frames:
            path = os.path.join(self.out_dir, 'replay.gif')
            try:
                import imageio.v2 as iio
                iio.mimwrite(path, self.frames, duration=1000.0 / self.fps, loop=0)
                self.videos['gif'] = path
            except Exception as exc:
                self.warn(f'no GIF written: {exc!r}')
                if os.path.exists(path):
                    os.remove(path)
        self.frames = []
        self.video = self.videos.get('mp4') or self.videos.get('gif') or ''
        if self.n_frames and self.formats and not self.video:
            self.warn('no video could be written; PNG frames only')
        return self.video

    def close(self):
        """Free the GL context (the videos are written by :meth:`finish`)."""
        if self.renderer is not None:
            try:
                self.renderer.close()
            except Exception:
                pass
            self.renderer = None
