"""PNG frames and a video of a MuJoCo replay, rendered headless. ROS-free.

MuJoCo picks its GL backend when it is first imported in the process: a process that renders sets
``MUJOCO_GL=egl`` before anything imports ``mujoco`` (the tracker node and the demo do).
"""
import os

import mujoco


class FrameRecorder:
    """PNG frames (and a GIF/MP4) of a replay, with a headless MuJoCo renderer.

    ``capture(data, step_index)`` writes a ``width`` x ``height`` frame every ``every`` steps
    into ``out_dir`` (``frame_00000.png``, ...); ``finish()`` writes ``replay.mp4`` (or
    ``replay.gif``) at ``fps``. Every failure is reported through ``warn(text)`` and switches
    recording off; it never raises.
    """

    def __init__(self, model, out_dir, width, height, every, fps, warn):
        self.out_dir, self.every, self.fps, self.warn = out_dir, max(1, int(every)), fps, warn
        self.frames, self.paths = [], []
        self.video = ''
        self.renderer = None
        try:
            os.makedirs(out_dir, exist_ok=True)
            self.renderer = mujoco.Renderer(model, height=int(height), width=int(width))
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = 1 if model.nbody > 1 else 0
            cam.distance, cam.azimuth, cam.elevation = 3.0, 90.0, -10.0
            self.camera = cam
        except Exception as exc:
            self._fail(f'rendering disabled: {exc!r} (set MUJOCO_GL=egl before mujoco is '
                       'imported and install libegl1/libgl1-mesa-dri)')

    def _fail(self, message):
        self.warn(message)
        self.close()
        self.renderer = None

    def capture(self, data, step_index):
        if self.renderer is None or step_index % self.every:
            return
        try:
            import imageio.v2 as iio
            self.renderer.update_scene(data, camera=self.camera)
            img = self.renderer.render()
            path = os.path.join(self.out_dir, f'frame_{len(self.paths):05d}.png')
            iio.imwrite(path, img)
            self.paths.append(path)
            self.frames.append(img)
        except Exception as exc:
            self._fail(f'rendering stopped: {exc!r}')

    def finish(self):
        """Write the video (MP4 if an ffmpeg backend exists, else GIF); returns its path."""
        self.close()
        if not self.frames:
            return ''
        try:
            import imageio.v2 as iio
        except ImportError as exc:
            self.warn(f'no video written: {exc!r}')
            return ''
        for name, kwargs in (('replay.mp4', dict(fps=self.fps)),
                             ('replay.gif', dict(duration=1000.0 / self.fps, loop=0))):
            path = os.path.join(self.out_dir, name)
            try:
                iio.mimwrite(path, self.frames, **kwargs)
                self.video = path
                break
            except Exception:
                if os.path.exists(path):
                    os.remove(path)
        if not self.video:
            self.warn('no video backend could write the replay; PNG frames only')
        self.frames = []
        return self.video

    def close(self):
        if self.renderer is not None:
            try:
                self.renderer.close()
            except Exception:
                pass
            self.renderer = None
