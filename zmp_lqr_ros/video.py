"""
Offscreen video of a recorded walk: PyBullet TinyRenderer in a DIRECT client, imageio-ffmpeg.

Rendered after the walk from the recording (``walk.mcap``), never during it:
the robot is posed kinematically from the recorded ``pelvis/pose`` and
``joint_states`` (interpolated to the frame times; the physics is never
stepped), so rendering cannot change the walk. The planned footholds are
visual-only boxes (mass 0, no collision shape); the camera follows the
pelvis (position and heading low-passed, so steps do not shake it).

    python -m zmp_lqr_ros.video demo_output/walk.mcap --gif walk.gif --gif-start 3
"""

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time
from typing import Optional, Sequence

import numpy as np

from zmp_lqr_ros.robot.model import SOLE_LENGTH, SOLE_WIDTH
from zmp_lqr_ros.walk_recording import read_mcap, WalkRecording

FPS = 30                    # >= 25 frames per simulated second
WIDTH, HEIGHT = 640, 360    # modest: TinyRenderer is CPU-only
CAMERA_DISTANCE = 3.6       # m from the followed point
CAMERA_PITCH_DEG = -25.0
CAMERA_YAW_OFFSET_DEG = 50.0    # seen from the front left of the walking direction
CAMERA_SMOOTHING_S = 0.5    # time constant of the camera's low-pass on the pelvis
FOOT_COLOURS = {'left': (0.30, 0.45, 0.75, 1.0), 'right': (0.80, 0.30, 0.30, 1.0)}
GROUND_COLOUR = (0.82, 0.82, 0.80, 1.0)
GRID_COLOUR = (0.60, 0.60, 0.58, 1.0)
GRID_SPACING = 0.5          # m: ground lines that make the motion visible


@dataclass
class Poses:
    """The robot's recorded poses resampled at the frame times."""

    t: np.ndarray                   # (k,) sim time, s
    pelvis: np.ndarray              # (k, 3) pelvis frame origin
    orientation: np.ndarray         # (k, 4) pelvis quaternion x, y, z, w
    joint_names: list
    joints: np.ndarray              # (k, n) rad


def resample(rec: WalkRecording, fps: float = FPS, start: Optional[float] = None,
             duration: Optional[float] = None) -> Poses:
    """
    Return the poses at ``fps`` frames per simulated second over the recording.

    Positions and joints are linearly interpolated, orientations slerped.
    ValueError if the recording has no pelvis pose or joint states.
    """
    from scipy.spatial.transform import Rotation, Slerp
    if fps <= 0 or not math.isfinite(fps):
        raise ValueError(f'fps must be positive, got {fps}')
    if len(rec.pelvis_t) < 2 or len(rec.joint_t) < 2 or not rec.joint_names:
        raise ValueError('the recording needs pelvis/pose and joint_states to render')
    lo = max(rec.pelvis_t[0], rec.joint_t[0])
    hi = min(rec.pelvis_t[-1], rec.joint_t[-1])
    if start is not None:
        lo = max(lo, float(start))
    if duration is not None:
        hi = min(hi, lo + float(duration))
    if hi <= lo:
        raise ValueError(f'nothing to render between {lo:.3f} s and {hi:.3f} s')
    t = lo + np.arange(int(math.floor((hi - lo) * fps)) + 1) / fps
    pelvis = np.column_stack([np.interp(t, rec.pelvis_t, rec.pelvis[:, j]) for j in range(3)])
    pt, keep = np.unique(rec.pelvis_t, return_index=True)
    slerp = Slerp(pt, Rotation.from_quat(rec.pelvis_orientation[keep]))
    orientation = slerp(np.clip(t, pt[0], pt[-1])).as_quat()
    joints = np.column_stack([np.interp(t, rec.joint_t, rec.joint_position[:, j])
                              for j in range(rec.joint_position.shape[1])])
    return Poses(t, pelvis, orientation, list(rec.joint_names), joints)


def camera_targets(poses: Poses, smoothing: float = CAMERA_SMOOTHING_S) -> tuple:
    """Return the camera's followed point (k, 3) and heading (k,) rad: low-passed pelvis."""
    from scipy.spatial.transform import Rotation
    yaw = np.unwrap(Rotation.from_quat(poses.orientation).as_euler('ZYX')[:, 0])
    target = poses.pelvis.copy()
    heading = yaw.copy()
    for k in range(1, len(poses.t)):
        a = 1.0 - math.exp(-(poses.t[k] - poses.t[k - 1]) / smoothing)
        target[k] = target[k - 1] + a * (poses.pelvis[k] - target[k - 1])
        heading[k] = heading[k - 1] + a * (yaw[k] - heading[k - 1])
    target[:, 2] = 0.8     # about the middle of the standing robot: it stays in the frame
    return target, heading


class WalkRenderer:
    """A DIRECT PyBullet client with the robot, the ground and the planned footholds."""

    def __init__(self, width: int = WIDTH, height: int = HEIGHT, urdf: Optional[str] = None,
                 footholds: Sequence[tuple] = ()):
        """Load the URDF (never simulated) and the visual-only footholds (side, x, y, yaw)."""
        import pybullet
        from zmp_lqr_ros.resources import urdf_path
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(f'frame size {width}x{height}: need even sizes >= 16')
        self.pb = pybullet
        self.width, self.height = int(width), int(height)
        self.client = pybullet.connect(pybullet.DIRECT)
        c = self.client
        self._add_ground(footholds)
        for side, x, y, yaw in footholds:
            shape = pybullet.createVisualShape(
                pybullet.GEOM_BOX, halfExtents=[SOLE_LENGTH / 2, SOLE_WIDTH / 2, 0.002],
                rgbaColor=FOOT_COLOURS.get(side, (0.5, 0.5, 0.5, 1.0)), physicsClientId=c)
            pybullet.createMultiBody(0.0, -1, shape, [x, y, 0.001],
                                     pybullet.getQuaternionFromEuler([0, 0, yaw]),
                                     physicsClientId=c)
        self.robot = pybullet.loadURDF(str(urdf or urdf_path()), [0, 0, 1], useFixedBase=True,
                                       physicsClientId=c)
        info = pybullet.getDynamicsInfo(self.robot, -1, physicsClientId=c)
        self._inertial_pos, self._inertial_orn = info[3], info[4]
        self.joint_index = {}
        for i in range(pybullet.getNumJoints(self.robot, physicsClientId=c)):
            self.joint_index[pybullet.getJointInfo(self.robot, i, physicsClientId=c)[1]
                             .decode()] = i
        self._projection = pybullet.computeProjectionMatrixFOV(
            fov=45.0, aspect=self.width / self.height, nearVal=0.05, farVal=40.0,
            physicsClientId=c)

    def _add_ground(self, footholds: Sequence[tuple], margin: float = 6.0) -> None:
        """Add the ground: a visual-only box textured with lines every GRID_SPACING m."""
        import tempfile
        import imageio.v2 as imageio
        pb, c = self.pb, self.client
        xy = np.array([(x, y) for _, x, y, _ in footholds] + [(0.0, 0.0)])
        cells = int(math.ceil((np.ptp(xy, axis=0).max() + 2 * margin) / GRID_SPACING))
        centre = np.round(0.5 * (xy.min(axis=0) + xy.max(axis=0)) / GRID_SPACING) * GRID_SPACING
        half = 0.5 * cells * GRID_SPACING
        # one texture instead of one body per line: TinyRenderer's cost grows per body
        texture = np.empty((16 * cells, 16 * cells, 3), np.uint8)
        texture[:] = np.array(GROUND_COLOUR[:3]) * 255
        texture[::16] = texture[:, ::16] = np.array(GRID_COLOUR[:3]) * 255
        shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[half, half, 0.01],
                                     physicsClientId=c)
        ground = pb.createMultiBody(0.0, -1, shape, [centre[0], centre[1], -0.01],
                                    physicsClientId=c)
        with tempfile.TemporaryDirectory() as directory:
            path = Path(directory) / 'ground.png'
            imageio.imwrite(path, texture)
            texture_id = pb.loadTexture(str(path), physicsClientId=c)
        pb.changeVisualShape(ground, -1, textureUniqueId=texture_id, rgbaColor=[1, 1, 1, 1],
                             physicsClientId=c)

    def set_pose(self, pelvis, orientation, joint_names: Sequence[str], q) -> None:
        """Pose the robot: pelvis frame origin and quaternion (xyzw), joints by name."""
        pb, c = self.pb, self.client
        # PyBullet places the base by its inertial frame, not by the URDF link origin
        base, base_orn = pb.multiplyTransforms(list(pelvis), list(orientation),
                                               self._inertial_pos, self._inertial_orn)
        pb.resetBasePositionAndOrientation(self.robot, base, base_orn, physicsClientId=c)
        for name, value in zip(joint_names, q):
            index = self.joint_index.get(name)
            if index is not None:
                pb.resetJointState(self.robot, index, float(value), physicsClientId=c)

    def hide_robot(self) -> None:
        """Move the robot far below the ground (for a background frame)."""
        self.pb.resetBasePositionAndOrientation(self.robot, [0, 0, -100], [0, 0, 0, 1],
                                                physicsClientId=self.client)

    def render(self, target, heading: float) -> np.ndarray:
        """Return the (height, width, 3) uint8 frame of a camera looking at ``target``."""
        pb = self.pb
        view = pb.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(target), distance=CAMERA_DISTANCE,
            yaw=math.degrees(heading) + 90.0 + CAMERA_YAW_OFFSET_DEG,
            pitch=CAMERA_PITCH_DEG, roll=0.0, upAxisIndex=2, physicsClientId=self.client)
        _, _, rgba, _, _ = pb.getCameraImage(
            self.width, self.height, view, self._projection, renderer=pb.ER_TINY_RENDERER,
            lightDirection=[0.4, -0.6, 1.0], shadow=0, physicsClientId=self.client)
        return np.reshape(np.asarray(rgba, np.uint8), (self.height, self.width, 4))[:, :, :3]

    def close(self) -> None:
        """Disconnect the client."""
        if self.client is not None:
            self.pb.disconnect(physicsClientId=self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def footholds_of(rec: WalkRecording) -> list:
    """Return the planned footholds (side, x, y, yaw) of a recording."""
    return [(side, float(rec.planned_xy[i, 0]), float(rec.planned_xy[i, 1]),
             float(rec.planned_yaw[i])) for i, side in enumerate(rec.planned_sides)]


def render_frames(rec: WalkRecording, fps: float = FPS, width: int = WIDTH,
                  height: int = HEIGHT, start: Optional[float] = None,
                  duration: Optional[float] = None):
    """Yield the frames (uint8 arrays) of the recording, one per 1/fps simulated second."""
    poses = resample(rec, fps, start, duration)
    targets, headings = camera_targets(poses)
    with WalkRenderer(width, height, footholds=footholds_of(rec)) as renderer:
        for k in range(len(poses.t)):
            renderer.set_pose(poses.pelvis[k], poses.orientation[k], poses.joint_names,
                              poses.joints[k])
            yield renderer.render(targets[k], headings[k])


def render_walk(rec: WalkRecording, path, fps: float = FPS, width: int = WIDTH,
                height: int = HEIGHT, start: Optional[float] = None,
                duration: Optional[float] = None) -> dict:
    """Write the walk to an mp4 (H.264); return frames, size, fps and render time per frame."""
    import imageio.v2 as imageio
    frames = 0
    render_s = 0.0
    writer = imageio.get_writer(str(path), fps=fps, codec='libx264', quality=7,
                                macro_block_size=1, ffmpeg_log_level='error')
    try:
        iterator = render_frames(rec, fps, width, height, start, duration)
        while True:
            begin = time.perf_counter()
            frame = next(iterator, None)
            render_s += time.perf_counter() - begin
            if frame is None:
                break
            writer.append_data(frame)
            frames += 1
    finally:
        writer.close()
    return {'file': Path(path).name, 'frames': frames, 'fps': fps, 'width': width,
            'height': height, 'render_ms_per_frame': 1e3 * render_s / max(frames, 1)}


def write_gif(rec: WalkRecording, path, start: Optional[float] = None, duration: float = 4.0,
              fps: float = 12.0, width: int = 400, height: int = 224) -> dict:
    """Write a short, small looping GIF of the walk (e.g. for the README)."""
    import imageio.v2 as imageio
    frames = list(render_frames(rec, fps, width, height, start, duration))
    imageio.mimsave(str(path), frames, duration=1.0 / fps, loop=0)
    return {'file': Path(path).name, 'frames': len(frames),
            'bytes': Path(path).stat().st_size}


def main(argv=None) -> int:
    """Render a recorded walk (walk.mcap) to mp4 and optionally a GIF."""
    p = argparse.ArgumentParser(prog='python -m zmp_lqr_ros.video', description=main.__doc__)
    p.add_argument('recording', type=Path, help='walk.mcap written by zmp-lqr-demo')
    p.add_argument('--output', type=Path, default=None, help='mp4 path (default: beside it)')
    p.add_argument('--fps', type=float, default=FPS)
    p.add_argument('--size', default=f'{WIDTH}x{HEIGHT}', help='WIDTHxHEIGHT, even sizes')
    p.add_argument('--gif', type=Path, default=None, help='also write a short GIF here')
    p.add_argument('--gif-start', type=float, default=None, help='GIF start, sim s')
    p.add_argument('--gif-duration', type=float, default=4.0, help='GIF length, sim s')
    args = p.parse_args(argv)
    try:
        width, height = (int(v) for v in args.size.lower().split('x'))
        rec = read_mcap(args.recording)
        output = args.output or args.recording.with_suffix('.mp4')
        stats = render_walk(rec, output, args.fps, width, height)
        print(f"{output}: {stats['frames']} frames {width}x{height} at {args.fps:g} fps, "
              f"{stats['render_ms_per_frame']:.1f} ms per frame")
        if args.gif is not None:
            gif = write_gif(rec, args.gif, args.gif_start, args.gif_duration)
            print(f"{args.gif}: {gif['frames']} frames, {gif['bytes'] / 1e6:.2f} MB")
    except (OSError, ValueError, RuntimeError) as err:
        print(f'video: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
