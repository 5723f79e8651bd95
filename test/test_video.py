"""The offscreen video of a recorded walk: frames, file, robot pose and camera."""

import numpy as np
import pytest

from zmp_lqr_ros import video
from zmp_lqr_ros.walk_recording import WalkRecording
from zmp_lqr_ros.robot.model import ACTUATED_JOINTS
from zmp_lqr_ros.robot.rotations import matrix_to_quat
from zmp_lqr_ros.robot.simulator import Simulator

pytestmark = pytest.mark.sim

WIDTH, HEIGHT = 160, 96


@pytest.fixture(scope='module')
def standing():
    """Return the simulator's standing state: pelvis pose, joints and sole positions."""
    with Simulator() as sim:
        state = sim.reset_standing()
        quat = np.array(matrix_to_quat(state.pelvis_rotation))
        return state, quat, sim.sole_link_ids


def sliding_recording(standing, duration=0.5, distance=2.0):
    """Return the standing robot carried ``distance`` m forward in ``duration`` s."""
    state, quat, _ = standing
    rec = WalkRecording()
    t = np.arange(0.0, duration + 1e-9, 0.004)
    rec.pelvis_t = rec.joint_t = t
    rec.pelvis = np.tile(np.append(state.pelvis_position, 0.0), (len(t), 1))
    rec.pelvis[:, 0] += distance * t / duration
    rec.pelvis_orientation = np.tile(quat, (len(t), 1))
    rec.joint_names = list(ACTUATED_JOINTS)
    rec.joint_position = np.tile(state.q, (len(t), 1))
    rec.planned_sides = ['left', 'right']
    rec.planned_xy = np.array([[0.5, 0.13], [1.0, -0.13]])
    rec.planned_yaw = np.zeros(2)
    return rec


def robot_pixels(frame, background, level=30):
    """Return the fraction of pixels that differ from the background by more than ``level``."""
    diff = np.abs(frame.astype(int) - background.astype(int)).max(axis=2)
    return float(np.mean(diff > level))


def test_the_robot_is_posed_where_the_simulator_put_it(standing):
    """Sole links after set_pose against the simulator's own kinematics (1e-6 m)."""
    state, quat, sole_ids = standing
    import pybullet
    with video.WalkRenderer(WIDTH, HEIGHT) as renderer:
        renderer.set_pose(state.pelvis_position, quat, ACTUATED_JOINTS, state.q)
        for side, link in sole_ids.items():
            position = pybullet.getLinkState(renderer.robot, link,
                                             physicsClientId=renderer.client)[4]
            assert np.asarray(position) == pytest.approx(state.sole_positions[side], abs=1e-6)
        # without the inertial-frame correction the soles would be off by the base offset
        offset = np.linalg.norm(renderer._inertial_pos)
        assert offset > 0.01


def test_frames_show_the_robot_and_the_camera_follows_it(standing):
    rec = sliding_recording(standing)
    poses = video.resample(rec, fps=30)
    targets, headings = video.camera_targets(poses)
    with video.WalkRenderer(WIDTH, HEIGHT, footholds=video.footholds_of(rec)) as renderer:
        shown = []
        for k in (0, len(poses.t) - 1):
            renderer.set_pose(poses.pelvis[k], poses.orientation[k], poses.joint_names,
                              poses.joints[k])
            frame = renderer.render(targets[k], headings[k])
            renderer.hide_robot()
            shown.append(robot_pixels(frame, renderer.render(targets[k], headings[k])))
        assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
        # a deliberately wrong pose: the robot 50 m away is not in the frame
        renderer.set_pose(poses.pelvis[0] + [50.0, 0.0, 0.0], poses.orientation[0],
                          poses.joint_names, poses.joints[0])
        frame_away = renderer.render(targets[0], headings[0])
        renderer.hide_robot()
        away = robot_pixels(frame_away, renderer.render(targets[0], headings[0]))
    # the robot covers a good part of the frame at the start and after sliding 2 m
    assert min(shown) > 0.03, shown
    assert away == 0.0


def test_the_mp4_has_every_frame_at_the_right_size(standing, tmp_path):
    import imageio.v2 as imageio
    rec = sliding_recording(standing, duration=0.5)
    stats = video.render_walk(rec, tmp_path / 'walk.mp4', fps=30, width=WIDTH, height=HEIGHT)
    assert stats['frames'] == 16                      # 0 .. 0.5 s at 30 per sim second
    reader = imageio.get_reader(str(tmp_path / 'walk.mp4'))
    assert reader.count_frames() == 16
    assert reader.get_meta_data()['size'] == (WIDTH, HEIGHT)
    assert reader.get_meta_data()['fps'] == pytest.approx(30.0)
    reader.close()


def test_bad_inputs_are_refused(standing):
    rec = sliding_recording(standing)
    with pytest.raises(ValueError, match='fps'):
        video.resample(rec, fps=0.0)
    with pytest.raises(ValueError, match='even'):
        video.WalkRenderer(161, 96)
    empty = WalkRecording()
    with pytest.raises(ValueError, match='pelvis/pose and joint_states'):
        video.resample(empty)
