# Copyright 2026 The shimmy_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Animations of a run: the rig seen from above beside its delta(t), as a GIF (or MP4).

Left, the top view in the frame that moves on with the king pin
(:mod:`shimmy_ros.model.geometry`): the rail, the carriage at y, the fork swung by delta, the
wheel at its contact point ``e`` behind the king pin, the fork's centre of mass, the side
force Y as an arrow along the wheel's lateral axis, and the contact point's trace on the
ground over the last :data:`shimmy_ros.views.scene.TRACE_S`. Right, delta(t) with a
cursor at the frame's time. :func:`frame_geometry` says what one frame draws (the tests
compare it with the recording); :func:`write_animation` draws and writes them all
(matplotlib, extra ``plot``: Pillow for GIF, ffmpeg for MP4).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import shutil

import numpy as np
from shimmy_ros.model.equations import DELTA, Y_FORCE, Y_POS
from shimmy_ros.model.geometry import centre_of_mass, contact_point, lateral_axis
from shimmy_ros.views.scene import ARROW_M_PER_N, TRACE_S

#: frames per second of the animation file
FPS = 20
#: the most frames an animation may have (at 20 fps, 150 s of animation; a frame is drawn
#: and written one at a time, so memory does not grow with them)
MAX_FRAMES = 3000


@dataclass
class Motion:
    """A run's states to animate: times [s], y [m], delta [rad], Y [N] (NaN: not known)."""

    t: np.ndarray
    y: np.ndarray
    delta: np.ndarray
    Y: np.ndarray
    e: float                  #: contact point behind the king pin [m]
    f: float                  #: centre of mass behind the king pin [m]
    v: float                  #: forward speed [m/s], for the trace on the ground
    scale: float = 1.0        #: y and delta drawn this many times larger (small swings)

    @classmethod
    def of_states(cls, t: np.ndarray, x: np.ndarray, p) -> 'Motion':
        """Make the Motion of simulated full states ``x`` (N, 5) with the geometry of ``p``."""
        return cls(t, x[:, Y_POS], x[:, DELTA], x[:, Y_FORCE], p.e, p.f, p.v)


def frame_times(motion: Motion, t_from: float, t_to: float, speed: float, fps: float = FPS):
    """Return each frame's simulated time: ``speed`` simulated seconds a second of animation."""
    t_from = max(t_from, float(motion.t[0]))
    t_to = min(t_to, float(motion.t[-1]))
    if not t_to > t_from:
        raise ValueError(f'nothing to animate between {t_from:g} s and {t_to:g} s (the run '
                         f'covers {motion.t[0]:g}-{motion.t[-1]:g} s)')
    return t_from + np.arange(frames_of(t_to - t_from, speed, fps)) * speed / fps


def frame_geometry(motion: Motion, when: float) -> dict:
    """Return what the frame at simulated time ``when`` [s] draws, from the state there."""
    i = int(np.clip(np.searchsorted(motion.t, when), 0, len(motion.t) - 1))
    k = motion.scale
    y, delta, Y = k * float(motion.y[i]), k * float(motion.delta[i]), float(motion.Y[i])
    cx, cy = contact_point(y, delta, motion.e)
    mx, my = centre_of_mass(y, delta, motion.f)
    ax, ay = lateral_axis(delta)
    length = 0.0 if not np.isfinite(Y) else Y * ARROW_M_PER_N
    past = (motion.t >= motion.t[i] - TRACE_S) & (motion.t <= motion.t[i])
    tx, ty = contact_point(k * motion.y[past], k * motion.delta[past], motion.e)
    tx = tx - motion.v * (motion.t[i] - motion.t[past])
    return {'t': float(motion.t[i]), 'y': y, 'delta': delta, 'Y': Y,
            'king_pin': (0.0, y), 'fork': ((0.0, float(cx)), (y, float(cy))),
            'contact': (float(cx), float(cy)), 'centre_of_mass': (float(mx), float(my)),
            'arrow': (float(cx), float(cy), float(length * ax), float(length * ay)),
            'trace': (tx, ty)}


def frames_of(span: float, speed: float, fps: float = FPS) -> int:
    """Return the frames of an animation of ``span`` simulated seconds [s] (frame_times')."""
    return max(1, int(round(span / speed * fps)))


def too_many_frames(span: float, speed: float, fps: float = FPS) -> str:
    """Say why an animation of ``span`` [s] would have too many frames ('' if it would not)."""
    n = frames_of(span, speed, fps)
    if n <= MAX_FRAMES:
        return ''
    return (f'--speed {speed:g} on {span:g} s at {fps:g} fps is {n} frames; at most '
            f'{MAX_FRAMES}: raise --speed, lower --fps or narrow --from/--to')


class StreamingGif:
    """
    A GIF written a frame at a time (matplotlib's writer interface): memory for one frame.

    The palette is the first frame's (the rig's few colours), every frame mapped to it;
    matplotlib's PillowWriter keeps every frame in memory until the end instead.
    """

    def __init__(self, fps: float):
        self.fps, self.fh, self.palette, self.frames = fps, None, None, 0
        #: draw the whole figure for each frame (False: the caller has drawn it, blitting)
        self.redraw = True

    def saving(self, fig, outfile, dpi):
        import contextlib

        @contextlib.contextmanager
        def context():
            self.fig, self.fh = fig, open(outfile, 'wb')
            try:
                yield self
                self.fh.write(b';')   # the GIF trailer
            finally:
                self.fh.close()
        return context()

    def grab_frame(self, **savefig_kwargs) -> None:
        from PIL import GifImagePlugin, Image
        if self.redraw:
            self.fig.canvas.draw()
        rgb = Image.frombuffer('RGBA', self.fig.canvas.get_width_height(),
                               self.fig.canvas.buffer_rgba()).convert('RGB')
        if self.palette is None:
            self.palette = rgb.quantize(colors=255)
            header, _ = GifImagePlugin.getheader(self.palette, info={'loop': 0})
            self.fh.write(b''.join(header))
        frame = rgb.quantize(palette=self.palette, dither=Image.Dither.NONE)
        self.fh.write(b''.join(GifImagePlugin.getdata(frame, duration=round(1000 / self.fps))))
        self.frames += 1


def write_problem(path) -> str:
    """Say why an animation cannot be written to ``path`` ('' if it can), before drawing it."""
    import os
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ('.gif', '.mp4'):
        return f'{path}: an animation is a .gif or an .mp4'
    if suffix == '.mp4' and shutil.which('ffmpeg') is None:
        return f'{path}: an .mp4 needs ffmpeg, which is not installed here: write a .gif'
    folder = path.parent if str(path.parent) else Path('.')
    if not folder.is_dir():
        return f'{path}: no folder {folder}'
    if not os.access(folder, os.W_OK):
        return f'{path}: cannot write there (permission denied)'
    return ''


def _writer(path: Path, fps: float):
    from matplotlib import animation
    problem = write_problem(path)
    if problem:
        raise ValueError(problem)
    if path.suffix.lower() == '.gif':
        return StreamingGif(fps)
    return animation.FFMpegWriter(fps=fps)


class Drawing:
    """
    The figure of an animation and its artists; :meth:`update` draws one frame.

    With ``blit`` the still parts (axes, the recorded angle, the layout) are drawn once and
    each frame draws only the moving artists over them (:meth:`render`): a tenth of the time
    of a whole figure with its layout each frame.
    """

    def __init__(self, motion: Motion, times: np.ndarray, title: str = '', blit: bool = False):
        from shimmy_ros.views.figures import pyplot
        plt = pyplot()
        self.motion, self.times = motion, times
        self.fig, (self.top, self.plot) = plt.subplots(
            1, 2, figsize=(10, 4.2), gridspec_kw={'width_ratios': [1, 1.3]},
            constrained_layout=True)
        k = motion.scale
        reach = float(np.max(np.abs(k * motion.y) + motion.e * np.abs(np.sin(k * motion.delta))))
        span = max(reach, 0.4 * motion.e) + 0.4
        self.top.set_xlim(-motion.e - 1.5, 0.6)     # the trace runs off to the left
        self.top.set_ylim(-span, span)
        self.top.set_aspect('equal', adjustable='box')
        self.top.set_xlabel('x [m] (forward, moving with the king pin)')
        self.top.set_ylabel('y [m]')
        self.top.axvline(0.0, color='0.7', lw=4, zorder=0)             # the rail
        self.trace, = self.top.plot([], [], color='tab:green', lw=1.2)
        self.fork, = self.top.plot([], [], color='tab:orange', lw=4, solid_capstyle='round')
        self.wheel, = self.top.plot([], [], color='k', lw=7, solid_capstyle='butt')
        self.carriage, = self.top.plot([], [], 's', color='tab:blue', ms=12)
        self.com, = self.top.plot([], [], 'o', color='tab:purple', ms=6)
        self.arrow = self.top.annotate('', xy=(0, 0), xytext=(0, 0),
                                       arrowprops={'arrowstyle': '->', 'color': 'tab:red',
                                                   'lw': 2})
        self.plot.plot(motion.t, motion.delta, color='tab:blue', lw=0.9)
        self.plot.set_xlim(times[0], times[-1] if times[-1] > times[0] else times[0] + 1)
        self.plot.set_xlabel('t [s]')
        self.plot.set_ylabel('fork angle delta [rad]')
        self.plot.grid(alpha=0.3)
        self.cursor = self.plot.axvline(times[0], color='tab:red', lw=1)
        self.title = title + (f' (y, delta drawn x{k:g})' if k != 1 else '')
        self.label = self.top.set_title(self.title)
        self.moving = (self.trace, self.fork, self.wheel, self.carriage, self.com, self.arrow,
                       self.cursor, self.label)
        self.background = self._still_background() if blit else None

    def _still_background(self):
        """Draw the still figure once, its layout then fixed; return its pixels."""
        for artist in self.moving:
            artist.set_animated(True)
        self.fig.canvas.draw()
        self.fig.set_layout_engine('none')
        return self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def render(self) -> None:
        """Draw the moving artists over the still background (blitting only)."""
        if self.background is None:
            return
        self.fig.canvas.restore_region(self.background)
        for artist in self.moving:
            artist.axes.draw_artist(artist)

    def update(self, k: int) -> dict:
        """Draw frame ``k``; return its geometry (what it drew)."""
        g = frame_geometry(self.motion, float(self.times[k]))
        (x0, x1), (y0, y1) = g['fork']
        cx, cy = g['contact']
        hx, hy = np.cos(g['delta']) * 0.3, np.sin(g['delta']) * 0.3   # the wheel, 0.6 m long
        self.fork.set_data([x0, x1], [y0, y1])
        self.wheel.set_data([cx - hx, cx + hx], [cy - hy, cy + hy])
        self.carriage.set_data([0.0], [g['y']])
        self.com.set_data([g['centre_of_mass'][0]], [g['centre_of_mass'][1]])
        self.trace.set_data(*g['trace'])
        ax, ay, dx, dy = g['arrow']
        self.arrow.set_position((ax, ay))
        self.arrow.xy = (ax + dx, ay + dy)
        self.cursor.set_xdata([g['t'], g['t']])
        self.label.set_text(f'{self.title}  t = {g["t"]:.2f} s'.strip())
        return g


def write_animation(path, motion: Motion, t_from: float = 0.0, t_to: float = float('inf'),
                    speed: float = 1.0, fps: float = FPS, title: str = '') -> int:
    """Write the animation of ``motion`` to ``path`` (.gif, or .mp4 with ffmpeg); its frames."""
    import os
    path = Path(path)
    writer = _writer(path, fps)
    times = frame_times(motion, t_from, t_to, speed, fps)
    problem = too_many_frames(times[-1] - times[0], speed, fps)
    if problem:
        raise ValueError(problem)
    blit = isinstance(writer, StreamingGif)   # ffmpeg's writer draws the figure itself
    drawing = Drawing(motion, times, title, blit=blit)
    writer.redraw = not blit
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp{path.suffix}')
    import matplotlib.pyplot as plt
    try:
        with writer.saving(drawing.fig, str(tmp), dpi=drawing.fig.dpi):
            for k in range(len(times)):
                drawing.update(k)
                drawing.render()
                writer.grab_frame()
        os.replace(tmp, path)
    finally:
        plt.close(drawing.fig)
        tmp.unlink(missing_ok=True)
    return len(times)
