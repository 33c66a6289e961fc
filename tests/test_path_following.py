"""Pure-pursuit follower and stuck recovery (clue_drake.core.path_following), driven
through a unicycle simulated here over synthetic grids."""

import math

import numpy as np
import pytest

from clue_drake.core.grid import FREE, OCCUPIED, GridLayer, GridSpec
from clue_drake.core.path_following import Command, FollowerParams, StuckMonitor, StuckParams, follow_path, turn_towards
from clue_drake.core.planning import PlanningParams, compute_distance_field, traversable_mask

TICK = 0.4
RADIUS = 0.18


def room(size=4.0):
    """A walled square room, 5 cm cells, 0.1 m walls along the edges."""
    spec = GridSpec((0.0, 0.0), 0.05, (int(size / 0.05),) * 2)
    codes = np.full(spec.shape, FREE, np.uint8)
    codes[:2, :] = codes[-2:, :] = codes[:, :2] = codes[:, -2:] = OCCUPIED
    return GridLayer(spec, codes)


def clearance(world: GridLayer, xy) -> float:
    """Distance from ``xy`` to the nearest occupied cell centre of the true world."""
    rows, cols = np.nonzero(world.data == OCCUPIED)
    return float(np.min(np.linalg.norm(world.spec.cell_to_world(rows, cols) - xy, axis=1)))


def drive(pose, command, world, substeps=8):
    """Integrate a unicycle for one tick; a substep that would bring the base within
    its radius of an occupied cell (half a cell's diagonal allowed) is not taken."""
    x, y, th = pose
    dt = TICK / substeps
    for _ in range(substeps):
        th = th + command.omega * dt
        nx, ny = x + command.v * dt * math.cos(th), y + command.v * dt * math.sin(th)
        if clearance(world, (nx, ny)) >= RADIUS - 0.035:
            x, y = nx, ny
    return np.array([x, y, math.atan2(math.sin(th), math.cos(th))])


def run(world, known, start, goal, ticks, monitor=None):
    """Replan on ``known`` every tick and follow; returns the poses and the ticks used."""
    params, follower = PlanningParams(), FollowerParams()
    pose, poses = np.asarray(start, float), [np.asarray(start, float)]
    for tick in range(ticks):
        virtual = monitor.blocked_points if monitor else None
        t = traversable_mask(known, params, agent_xy=pose[:2], virtual_obstacles_xy=virtual)
        path = compute_distance_field(t, known.spec, pose[:2]).path_to(goal, 0.5)
        command = follow_path(path.waypoints, pose, follower)
        if command.reached:
            return np.array(poses), tick
        if monitor:
            command = monitor.update(pose, command)
        pose = drive(pose, command, world)
        poses.append(pose)
    return np.array(poses), None


def test_commands_respect_jackal_limits():
    rng = np.random.default_rng(0)
    p = FollowerParams()
    for _ in range(200):
        path = np.cumsum(rng.normal(0, 1, (5, 2)), axis=0)
        pose = np.r_[rng.normal(0, 1, 2), rng.uniform(-math.pi, math.pi)]
        c = follow_path(path, pose, p)
        assert 0 <= c.v <= 0.5 + 1e-12 and abs(c.omega) <= 1.57 + 1e-12


def test_turns_in_place_when_heading_error_is_large():
    c = follow_path([[0, 0], [0, -2]], [0, 0, 0], FollowerParams())
    # Lookahead point (0, -0.5): error -pi/2 > 0.6 rad: turn on the spot at the limit.
    assert c.v == 0 and c.omega == pytest.approx(-1.57)
    c = turn_towards([0, 0, 0], 0.4, FollowerParams())
    assert (c.v, c.omega) == (0.0, pytest.approx(1.0))  # 2.5/s * 0.4 rad


def test_pure_pursuit_arc_and_slowdown():
    p = FollowerParams()
    assert (follow_path([[0, 0], [3, 0]], [0, 0, 0], p).v,
            follow_path([[0, 0], [3, 0]], [0, 0, 0], p).omega) == (0.5, 0.0)
    # Path 0.3 m to the left: lookahead (0.5, 0.3), alpha = atan(0.6) = 0.540 < 0.6 rad;
    # omega = 2 v sin(alpha) / L = 2 * 0.5 * 0.5145 / 0.5831 = 0.8824.
    c = follow_path([[0, 0.3], [3, 0.3]], [0, 0, 0], p)
    assert c.v == pytest.approx(0.5) and c.omega == pytest.approx(0.8824, abs=1e-4)
    # 0.2 m from the end: v = 0.5 * 0.2 / 0.5 = 0.2; within 0.1 m: reached.
    assert follow_path([[0, 0], [3, 0]], [2.8, 0, 0], p).v == pytest.approx(0.2)
    c = follow_path([[0, 0], [3, 0]], [2.95, 0, 0], p)
    assert c.reached and (c.v, c.omega) == (0.0, 0.0)


def test_reaches_a_goal_around_a_corner():
    world = room()
    world.data[30:, 30:] = OCCUPIED  # an L-shaped room: the north-east block is solid
    poses, ticks = run(world, world, start=(3.5, 0.75, math.pi / 2), goal=(0.75, 3.5), ticks=60)
    assert ticks is not None, "did not reach the goal"
    assert np.linalg.norm(poses[-1][:2] - [0.775, 3.525]) <= 0.1
    # Geodesic about 2.75 + 2.75 m round the inner corner at 0.2 m a tick, plus turns.
    assert 25 <= ticks <= 40
    assert min(clearance(world, p[:2]) for p in poses) >= RADIUS - 0.035


def test_stuck_monitor_detects_backs_off_and_rotates():
    m = StuckMonitor(StuckParams(), TICK)
    pose = np.array([1.0, 2.0, 0.0])
    want = Command(0.5, 0.0)
    out = [m.update(pose, want) for _ in range(7)]
    # Six ticks told to drive 6 * 0.5 * 0.4 = 1.2 m, moved 0: stuck on the 7th update.
    assert all(c is want for c in out[:6])
    assert (out[6].v, out[6].omega) == (-0.2, 0.0) and m.recovering
    assert np.allclose(m.blocked_points[-1], [1.28, 2.0])  # 0.28 m ahead
    rest = [m.update(pose, want) for _ in range(4)]
    assert [(c.v, c.omega) for c in rest] == [(-0.2, 0.0), (-0.2, 0.0), (0.0, 0.8), (0.0, 0.8)]
    assert not m.recovering and m.recoveries == 1 and not m.gave_up


def test_the_bumper_starts_the_recovery_at_the_first_contact():
    # The base reports one contact after the second forward command: backing off and the
    # point run into come at once, not after the six-tick window of the stuck detection.
    want = Command(0.5, 0.0)
    for bumper, backs_at in ((True, 2), (False, 6)):
        m = StuckMonitor(StuckParams(bumper=bumper), TICK)
        pose = np.array([1.0, 2.0, 0.0])
        out = [m.update(pose, want, contacts) for contacts in (0, 0, 1, 1, 1, 1, 1)]
        assert all(c is want for c in out[:backs_at]) and out[backs_at].v == -0.2
        assert np.allclose(m.blocked_points, [[1.28, 2.0]]) and m.bumps == int(bumper)
    # No bumper connected (contacts None): the stuck detection alone, as before.
    m = StuckMonitor(StuckParams(), TICK)
    assert [m.update(np.zeros(3), want, None) for _ in range(6)] == [want] * 6 and m.bumps == 0


def test_stuck_monitor_ignores_turning_and_gives_up_eventually():
    m = StuckMonitor(StuckParams(max_recoveries=2), TICK)
    pose = np.zeros(3)
    for _ in range(20):  # turning on the spot commands no distance: never stuck
        assert not m.recovering and m.update(pose, Command(0.0, 1.0)).v == 0.0
    for _ in range(100):
        m.update(pose, Command(0.5, 0.0))
        if m.gave_up:
            break
    assert m.recoveries == 3 and m.stuck_events == 3  # the third beyond max_recoveries=2
    m.update(np.array([1.5, 0.0, 0.0]), Command(0.5, 0.0))  # real progress resets the count
    assert m.recoveries == 0


def test_wedged_robot_recovers_and_progresses():
    known = room()
    world = room()
    world.data[39:41, 39:41] = OCCUPIED  # a thin pole at (2, 2) the map does not show
    monitor = StuckMonitor(StuckParams(), TICK)
    poses, ticks = run(world, known, start=(0.5, 2.0, 0.0), goal=(3.5, 2.0), ticks=80, monitor=monitor)
    assert monitor.stuck_events >= 1 and not monitor.gave_up
    first_blocked = monitor.blocked_points[0]
    assert np.linalg.norm(first_blocked - [2.0, 2.0]) < 0.15  # it learnt where the pole is
    assert ticks is not None and np.linalg.norm(poses[-1][:2] - [3.525, 2.025]) <= 0.1
    # Contact happens about 1.2 m in (6 ticks); the stuck verdict within 7 more ticks.
    moved = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    contact = int(np.argmax(moved < 1e-6))
    assert contact <= 9
    backing = next(i for i in range(contact, len(poses) - 1) if poses[i + 1][0] < poses[i][0] - 1e-3)
    assert backing - contact <= 7
