"""render_run: a video of a recorded run, rendered offscreen (headless) with MuJoCo.

    ros2 run capacity_bringup render_run <bag> out.mp4 [--fps 25] [--width 640 --height 480]
                                     [--sim-config FILE] [--compare NAME=BAG ...]

The model is rebuilt from the simulation config (``config/sim.yaml`` by default, the one the run
used), and every frame's state comes from the bag alone: ``/<arm>/joint_states`` positions of every
arm and ``/object/pose``, linearly interpolated to the frame time (held before the first and after
the last sample; quaternions normalised), then ``mj_forward``. On top of the arms and the object it
draws the operator's target (``/object/target_pose``) as a translucent green box (an ``mjvScene``
user geom) and, with Pillow, an overlay: sim time, the strategy, lambda (``/load_share``
shares[0]) and, per arm, a bar of its capacity (``/<arm>/capacity`` max_force, green) against its
setpoint (``/<arm>/force_setpoint`` force.z, white mark; the bar turns red when the setpoint
exceeds the capacity); these are held (the last value at or before the frame time). From a reflex
(``/<arm>/reflex``) on, red text names it ('REFLEX left_arm panda_joint2'); the frame at which it
happened has a red border.

Time base: sim time from the message header stamps; frames at t0 + k / fps for every k with
t0 + k / fps <= t_end (t0, t_end: first and last joint state), so a run of T s has
floor(T fps) + 1 frames and the video lasts that many frames / fps. ``render_comparison`` puts
several runs side by side on one time base (the union of their spans; a shorter run holds its
last state).

The pieces: :mod:`~capacity_bringup.render_track` (the bag as signals of sim time),
:mod:`~capacity_bringup.render_scene` (the model rendered offscreen for one state),
:mod:`~capacity_bringup.render_overlay` (text and bars), :mod:`~capacity_bringup.render_gl`
(the headless OpenGL context); this module writes the videos and is the command.

Headless OpenGL: ``MUJOCO_GL=egl`` (default here) or ``MUJOCO_GL=osmesa`` (what each needs:
:mod:`~capacity_bringup.render_gl`). Encoding: imageio with
imageio-ffmpeg's bundled ffmpeg (libx264, yuv420p; .mp4, .mkv or .mov).

Bad input (missing bag, a bag without joint states, an unwritable output, a bad option) prints one
line on stderr and exits 2; no usable OpenGL prints one line and exits 1.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Mapping, Optional

# render_gl first: it imports mujoco without letting it pick a GL backend. The names of the
# renderer's modules are re-exported here (this module is the renderer's one entry point).
from .render_gl import BACKENDS, BackendUnavailable, backend_available, gl_backend  # noqa: F401
from .render_track import (  # noqa: F401
    OBJECT_TOPIC, SHARE_TOPIC, TARGET_TOPIC, RenderError, RunTrack, Signal, frame_times, load_track)
from .render_scene import (  # noqa: F401
    ARM_RGBA, BACKGROUND, FLOOR_RGBA, TARGET_RGBA, CameraSpec, SceneRenderer)
from .render_overlay import Overlay

import numpy as np

from dual_arm_sim.model import BuiltModel, build_model

__all__ = ['RenderError', 'BackendUnavailable', 'CameraSpec', 'RunTrack', 'SceneRenderer',
           'gl_backend', 'backend_available', 'load_track', 'frame_times', 'render_run',
           'render_comparison', 'main']

VIDEO_SUFFIXES = ('.mp4', '.mkv', '.mov')


# --------------------------------------------------------------------------------------------
# Videos
# --------------------------------------------------------------------------------------------

def _check_output(out_path) -> Path:
    out = Path(out_path)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise RenderError(f'output {out}: unsupported extension {out.suffix or "(none)"!r} '
                          f'(use {", ".join(VIDEO_SUFFIXES)})')
    if out.is_dir():
        raise RenderError(f'output {out}: is a directory')
    parent = out.parent if str(out.parent) else Path('.')
    if not parent.is_dir():
        raise RenderError(f'output {out}: directory {parent} does not exist')
    existed = out.exists()
    try:                                   # a real probe (os.access says yes to root everywhere)
        with open(out, 'ab'):
            pass
        if not existed:
            out.unlink()
    except OSError as err:
        raise RenderError(f'output {out}: not writable ({err.strerror or err})') from None
    return out


def _check_size(fps, size):
    try:
        fps = float(fps)
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise RenderError(f'bad fps {fps!r} or size {size!r}') from None
    if not (0 < fps <= 240) or not math.isfinite(fps):
        raise RenderError(f'fps must be in (0, 240], got {fps}')
    if not (16 <= width <= 4096 and 16 <= height <= 4096) or width % 2 or height % 2:
        raise RenderError(f'size must be even numbers of pixels in [16, 4096], got {width}x{height}')
    return fps, width, height


def _built_model(sim_config) -> BuiltModel:
    from dual_arm_sim.config import load_config
    try:
        cfg = load_config(str(sim_config) if sim_config else None)
    except (OSError, ValueError) as err:
        raise RenderError(f'sim config {sim_config or "(default)"}: '
                          f'{" ".join(str(err).split())}') from None
    return build_model(cfg.model)


def _open_writer(out: Path, fps: float):
    import imageio.v2 as imageio
    try:
        return imageio.get_writer(str(out), format='FFMPEG', mode='I', fps=fps, codec='libx264',
                                  pixelformat='yuv420p', quality=8, macro_block_size=2,
                                  ffmpeg_log_level='error')
    except Exception as err:  # noqa: BLE001
        raise RenderError(f'output {out}: cannot write ({" ".join(str(err).split())})') from None


def _render_video(tracks: Mapping[str, RunTrack], out_path, fps, size, sim_config, camera,
                  titles: bool) -> dict:
    fps, width, height = _check_size(fps, size)
    out = _check_output(out_path)
    built = _built_model(sim_config)
    for name, track in tracks.items():
        unknown = [a for a in track.arms if a not in built.arms]
        if unknown:
            raise RenderError(f'bag {track.bag}: arm {unknown[0]} is not in the sim config '
                              f'(arms: {", ".join(built.arms)})')
    scale = max(tr.force_scale for tr in tracks.values())   # one bar scale for all panels
    for tr in tracks.values():
        tr.force_scale = scale
    t_start = min(tr.t_start for tr in tracks.values())
    t_end = max(tr.t_end for tr in tracks.values())
    times = frame_times(t_start, t_end, fps)
    overlay = Overlay(width, height)
    t_wall = time.perf_counter()
    # a reflex is marked on the first frame at or after it (at the first frame if it came before)
    reflex_frames = {name: sorted({min(int(np.searchsorted(times, ev['time'] - 1e-9)),
                                       len(times) - 1) for ev in tr.reflexes})
                     for name, tr in tracks.items()}
    render_s = 0.0
    writer = _open_writer(out, fps)
    done = False
    try:
        renderer = SceneRenderer(built, width, height, camera)
        try:
            for k, t in enumerate(times):
                panels = []
                for name, track in tracks.items():
                    t0 = time.perf_counter()
                    renderer.set_state(*track.state(t))
                    rgb = renderer.render()
                    render_s += time.perf_counter() - t0
                    title = name if titles and name != track.strategy else ''
                    panels.append(overlay.draw(rgb, track, t, title=title,
                                               reflex_frame=k in reflex_frames[name]))
                frame = panels[0] if len(panels) == 1 else np.concatenate(panels, 1)
                try:
                    writer.append_data(frame)
                except Exception as err:  # noqa: BLE001 - disk full, ffmpeg died
                    raise RenderError(f'output {out}: cannot write '
                                      f'({" ".join(str(err).split())})') from None
        finally:
            renderer.close()
        try:
            writer.close()
        except Exception as err:  # noqa: BLE001
            raise RenderError(f'output {out}: cannot write ({" ".join(str(err).split())})') \
                from None
        done = True
    finally:
        if not done:                       # no half-written video left behind
            try:
                writer.close()
            except Exception:  # noqa: BLE001
                pass
            try:
                out.unlink()
            except OSError:
                pass
    wall = time.perf_counter() - t_wall
    n = len(times)
    panels = len(tracks)
    return {
        'path': str(out),
        'frames': n,
        'fps': fps,
        'duration': n / fps,                       # s of video
        'sim_start': float(t_start),
        'sim_end': float(t_end),
        'size': [width * panels, height],
        'wall_time': wall,
        'render_fps': n / wall if wall > 0 else float('inf'),        # frames written per s, all in
        'gl_fps': n * panels / render_s if render_s > 0 else float('inf'),   # images rendered per s
        'backend': gl_backend(),
        'reflex_frames': reflex_frames if panels > 1 else next(iter(reflex_frames.values())),
    }


def render_run(bag_path, out_path, fps: float = 25, size=(640, 480), sim_config=None,
               camera: Optional[CameraSpec] = None) -> dict:
    """Render one recorded run into a video.

    Parameters
    ----------
    bag_path : path of the rosbag2 bag (directory)
    out_path : the video (.mp4, .mkv or .mov); its directory must exist
    fps : frames per second of sim time (the video plays in real time)
    size : (width, height) in pixels, even numbers
    sim_config : the sim.yaml the run used (default ``config/sim.yaml``)
    camera : CameraSpec, optional

    Returns
    -------
    dict
        path, frames, fps, duration (s of video = frames / fps), sim_start / sim_end (s), size,
        wall_time (s), render_fps (frames written per wall s, reading the bag excluded), gl_fps
        (MuJoCo images per s), backend, reflex_frames (indices of the frames marking a reflex).

    Raises
    ------
    RenderError
        Bad input (bag, output, size, sim config); the message names it.
    BackendUnavailable
        No headless OpenGL here.
    """
    _check_size(fps, size)
    _check_output(out_path)
    return _render_video({'': load_track(bag_path)}, out_path, fps, size, sim_config, camera,
                         titles=False)


def render_comparison(bags: Mapping[str, object], out_path, fps: float = 25, size=(640, 480),
                      sim_config=None, camera: Optional[CameraSpec] = None) -> dict:
    """Side-by-side video of several runs (``{name: bag path}``, left to right), one time base.

    Each panel is ``size``; the video is ``len(bags) * width`` x ``height``. Same return value as
    :func:`render_run` (``reflex_frames`` per name).
    """
    if not bags:
        raise RenderError('render_comparison: no bags given')
    _check_size(fps, size)
    _check_output(out_path)
    tracks = {str(name): load_track(path) for name, path in bags.items()}
    return _render_video(tracks, out_path, fps, size, sim_config, camera, titles=True)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _parser():
    import argparse

    class Parser(argparse.ArgumentParser):
        def error(self, message):          # one line, exit 2
            raise RenderError(message)

    p = Parser(prog='render_run', description='Render a recorded dual-arm run (rosbag2 bag) into '
               'a video, offscreen with MuJoCo (MUJOCO_GL=egl or osmesa).')
    p.add_argument('bag', help='the bag of the run (directory)')
    p.add_argument('out', help='the video to write (.mp4, .mkv, .mov)')
    p.add_argument('--fps', type=float, default=25.0, help='frames per s of sim time (default 25)')
    p.add_argument('--width', type=int, default=640, help='pixels (default 640; per panel)')
    p.add_argument('--height', type=int, default=480, help='pixels (default 480)')
    p.add_argument('--sim-config', default=None, help='the sim.yaml of the run (default '
                   'config/sim.yaml)')
    p.add_argument('--compare', nargs='+', metavar='NAME=BAG', default=None,
                   help='more runs shown side by side after the first (named by its folder)')
    return p


def _strip_ros_args(argv):
    out, skip = [], False
    for a in argv:
        if a == '--ros-args':
            skip = True
        elif skip and a == '--':
            skip = False
        elif not skip:
            out.append(a)
    return out


def main(argv=None) -> int:
    argv = _strip_ros_args(sys.argv[1:] if argv is None else list(argv))
    try:
        args = _parser().parse_args(argv)
        size = (args.width, args.height)
        if args.compare:
            bags = {Path(args.bag).name or args.bag: args.bag}
            for item in args.compare:
                name, sep, path = item.partition('=')
                if not sep or not name or not path:
                    raise RenderError(f'--compare {item!r}: expected NAME=BAG')
                bags[name] = path
            result = render_comparison(bags, args.out, fps=args.fps, size=size,
                                       sim_config=args.sim_config)
        else:
            result = render_run(args.bag, args.out, fps=args.fps, size=size,
                                sim_config=args.sim_config)
    except RenderError as err:
        print(f'render_run: error: {err}', file=sys.stderr)
        return 2
    except BackendUnavailable as err:
        print(f'render_run: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:         # the suite's Ctrl-C rule: a clean stop, exit 0
        print('render_run: interrupted', file=sys.stderr)
        return 0
    print(f'{result["path"]}: {result["frames"]} frames, {result["duration"]:.2f} s at '
          f'{result["fps"]:g} fps, {result["size"][0]}x{result["size"][1]}; rendered at '
          f'{result["render_fps"]:.1f} frames/s ({result["backend"]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
