"""DiffDriveBase through its ports: limits, straight lines, turning, walls."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from clue_drake.core.grid import GridLayer, GridSpec
from clue_drake.core.kinematics import FreeSpace, integrate_unicycle
from clue_drake.systems.diff_drive import DiffDriveBase, DiffDriveBaseParams
from clue_drake.systems.schedule import TickSchedule

SCHEDULE = TickSchedule()


def _sim(base, command):
    sim = Simulator(base)
    base.command_input.FixValue(sim.get_mutable_context(), np.asarray(command, dtype=float))
    return sim


def _out(base, sim, port):
    return port.Eval(base.GetMyContextFromRoot(sim.get_context()))


def _wall_mask():
    """5 m x 2 m of free floor with a wall filling x in [3.0, 3.5)."""
    spec = GridSpec((0.0, 0.0), 0.05, (40, 100))
    free = np.ones(spec.shape, dtype=bool)
    free[:, 60:70] = False
    return GridLayer(spec, free)


def test_straight_line_of_commanded_length():
    base = DiffDriveBase(DiffDriveBaseParams(), schedule=SCHEDULE, initial_pose=(1.0, 2.0, 0.0))
    sim = _sim(base, [0.5, 0.0])
    sim.AdvanceTo(4.0)  # updates at t = 0, 0.4, ..., 3.6: 4.0 s of driving
    # 0.05 s sub-steps: v ramps 0.05, 0.10, ..., 0.50 (1 m/s²) over 10 sub-steps
    # (0.05 * 2.75 = 0.1375 m), then 70 sub-steps at 0.5 m/s (1.75 m).
    x, y, th = _out(base, sim, base.state_output)
    assert x == pytest.approx(1.0 + 1.8875, abs=1e-9)
    assert y == pytest.approx(2.0, abs=1e-12) and th == pytest.approx(0.0, abs=1e-12)
    assert _out(base, sim, base.odometry_output)[0] == pytest.approx(1.8875, abs=1e-9)
    np.testing.assert_allclose(_out(base, sim, base.velocity_output), [0.5, 0.0], atol=1e-12)
    assert _out(base, sim, base.contact_count_output)[0] == 0


def test_speed_and_acceleration_limits():
    base = DiffDriveBase(DiffDriveBaseParams(), schedule=SCHEDULE)
    sim = _sim(base, [5.0, 10.0])  # far above the Jackal's 2.0 m/s and 4.0 rad/s
    sim.AdvanceTo(0.4)  # one update of 0.4 s
    v, w = _out(base, sim, base.velocity_output)
    assert v == pytest.approx(1.0 * 0.4) and w == pytest.approx(3.0 * 0.4)
    sim.AdvanceTo(4.0)
    np.testing.assert_allclose(_out(base, sim, base.velocity_output), [2.0, 4.0])
    # At full speed a circle of radius v/ω = 0.5 m: the pose stays within 1 m of its centre.
    sim.AdvanceTo(8.0)
    x, y, _ = _out(base, sim, base.state_output)
    assert math.hypot(x, y) <= 1.0 + 1e-9


def test_turns_in_place():
    base = DiffDriveBase(DiffDriveBaseParams(), schedule=SCHEDULE, initial_pose=(1.0, 1.0, 0.0))
    sim = _sim(base, [0.0, 1.0])
    sim.AdvanceTo(4.0)
    # ω ramps 0.15, 0.30, ..., 0.90 (3 rad/s², 6 sub-steps, 0.1575 rad) then 1.0 rad/s
    # for 74 sub-steps (3.7 rad): θ = 3.8575 rad, wrapped to [-π, π).
    x, y, th = _out(base, sim, base.state_output)
    assert (x, y) == (1.0, 1.0)
    assert th == pytest.approx(3.8575 - 2 * math.pi, abs=1e-9)
    assert _out(base, sim, base.odometry_output)[0] == 0.0


def test_cannot_pass_a_wall():
    base = DiffDriveBase(DiffDriveBaseParams(), schedule=SCHEDULE, collision_free=_wall_mask(),
                         initial_pose=(1.0, 1.0, 0.0))
    sim = _sim(base, [1.0, 0.0])
    xs = []
    for k in range(1, 26):  # 10 s, looking at every update
        sim.AdvanceTo(0.4 * k)
        xs.append(_out(base, sim, base.state_output)[0])
    assert max(xs) < 3.0
    assert xs[-1] > 3.0 - 0.05  # it got to the wall (sub-steps of at most 0.05 m)
    assert _out(base, sim, base.state_output)[1] == 1.0
    # It reached the wall after ~2.5 s and was blocked in every later period.
    assert 15 <= _out(base, sim, base.contact_count_output)[0] <= 20
    assert _out(base, sim, base.velocity_output)[0] < 1.0  # stalled, not at full speed


def test_slides_along_a_wall():
    base = DiffDriveBase(DiffDriveBaseParams(stop_on_contact=False), schedule=SCHEDULE,
                         collision_free=_wall_mask(), initial_pose=(2.5, 0.2, math.pi / 4))
    sim = _sim(base, [0.5, 0.0])
    sim.AdvanceTo(4.0)
    x, y, th = _out(base, sim, base.state_output)
    assert x < 3.0
    assert th == pytest.approx(math.pi / 4)
    # Without the stop on contact the slide drops only the x part of each blocked
    # sub-step and keeps the wheel speed, so y climbs exactly as if unblocked: 0.2 +
    # 1.8875 sin 45° (see the straight-line test for 1.8875 m).
    assert y == pytest.approx(0.2 + 1.8875 * math.sin(math.pi / 4), abs=1e-9)
    assert x > 3.0 - 0.05
    assert _out(base, sim, base.contact_count_output)[0] > 0


@pytest.mark.parametrize("stop_on_contact", [True, False])
def test_a_contact_stops_the_base_so_the_reverse_after_it_drives_clear(stop_on_contact):
    """Driving at 45 deg into the wall at x = 3.0, then reversing as the follower's
    bumper recovery does: with the stop on contact the base is at rest after the
    contact and the reverse takes it straight out; without it the base carries its
    0.5 m/s into the wall for the next tick too, a second contact."""
    c45 = math.cos(math.pi / 4)
    base = DiffDriveBase(DiffDriveBaseParams(stop_on_contact=stop_on_contact), schedule=SCHEDULE,
                         collision_free=_wall_mask(), initial_pose=(2.5, 0.2, math.pi / 4))
    sim = _sim(base, [0.5, 0.0])
    # Four ticks (32 sub-steps) drive 0.1375 + 22 x 0.025 = 0.6875 m to x = 2.9861; the
    # fifth tick's first sub-step would cross x = 3.0, so it slides (y only, 0.025 sin 45°).
    sim.AdvanceTo(2.0)
    x, y, _ = _out(base, sim, base.state_output)
    assert _out(base, sim, base.contact_count_output)[0] == 1
    if stop_on_contact:
        assert x == pytest.approx(2.5 + 0.6875 * c45, abs=1e-12)
        assert y == pytest.approx(0.2 + 0.7125 * c45, abs=1e-12)
        np.testing.assert_array_equal(_out(base, sim, base.velocity_output), [0.0, 0.0])
        assert _out(base, sim, base.odometry_output)[0] == pytest.approx(0.6875 + 0.025 * c45)
    else:  # the whole fifth tick slides at 0.5 m/s
        assert y == pytest.approx(0.2 + 0.8875 * c45, abs=1e-12)
        np.testing.assert_allclose(_out(base, sim, base.velocity_output), [0.5, 0.0])
    base.command_input.FixValue(base.GetMyContextFromRoot(sim.get_mutable_context()), [-0.2, 0.0])
    sim.AdvanceTo(2.4)
    x2, y2, _ = _out(base, sim, base.state_output)
    if stop_on_contact:
        # From rest: v = -0.05, -0.10, -0.15, then -0.2 for five sub-steps: 0.065 m back.
        assert _out(base, sim, base.contact_count_output)[0] == 1
        np.testing.assert_allclose([x2, y2], [x - 0.065 * c45, y - 0.065 * c45], atol=1e-12)
    else:  # v slews 0.45, 0.40, ..., 0.10: still forward, into the wall
        assert _out(base, sim, base.contact_count_output)[0] == 2
        assert y2 > y


def test_rejects_blocked_or_bad_poses():
    with pytest.raises(ValueError, match="collision-free"):
        DiffDriveBase(collision_free=_wall_mask(), initial_pose=(3.2, 1.0, 0.0))
    with pytest.raises(ValueError, match="TickSchedule.period"):
        DiffDriveBase(schedule=TickSchedule(period=0.0))
    with pytest.raises(ValueError, match="max_speed"):
        DiffDriveBaseParams(max_speed=-1.0)
    with pytest.raises(ValueError, match="stop_on_contact must be true or false, got 'yes'"):
        DiffDriveBaseParams(stop_on_contact="yes")
    base = DiffDriveBase(collision_free=_wall_mask(), initial_pose=(1.0, 1.0, 0.0))
    context = base.CreateDefaultContext()
    with pytest.raises(ValueError, match="collision-free"):
        base.set_pose(context, (10.0, 1.0, 0.0))  # off the grid
    base.set_pose(context, (2.0, 1.5, 1.0))
    np.testing.assert_allclose(base.state_output.Eval(context), [2.0, 1.5, 1.0])


def test_unicycle_arc_and_free_space():
    # A quarter circle of radius 1 from the origin heading +x ends at (1, 1) heading +y.
    np.testing.assert_allclose(integrate_unicycle((0, 0, 0), 1.0, 1.0, math.pi / 2),
                               [1.0, 1.0, math.pi / 2], atol=1e-12)
    free = FreeSpace(_wall_mask())
    assert free.point((2.99, 1.0)) and not free.point((3.0, 1.0))
    assert not free.segment((2.0, 1.0), (4.0, 1.0))  # both ends free, crosses the wall
    assert free.segment((2.0, 1.0), (2.9, 1.9))
    assert not free.point((-0.01, 1.0))  # outside the grid


def _door_mask(opening: float):
    """4 m x 2 m of floor at 1 cm cells, a 0.1 m wall across x = [2.0, 2.1) with a
    centred opening ``opening`` wide."""
    spec = GridSpec((0.0, -1.0), 0.01, (200, 400))
    free = np.ones(spec.shape, dtype=bool)
    rows = np.arange(spec.rows)
    y = spec.origin[1] + (rows + 0.5) * spec.resolution
    free[np.abs(y) > opening / 2, 200:210] = False
    return GridLayer(spec, free)


@pytest.mark.parametrize("extra, passes", [(0.10, True), (-0.05, False)])
def test_box_base_passes_a_door_wider_than_its_chassis_only(extra, passes):
    params = DiffDriveBaseParams(collision="box")
    door = _door_mask(params.chassis_width + extra)
    base = DiffDriveBase(params, schedule=SCHEDULE, collision_free=door, initial_pose=(1.0, 0.0, 0.0))
    sim = _sim(base, [0.5, 0.0])
    sim.AdvanceTo(4.0)  # 1.89 m of driving if nothing is in the way
    x = _out(base, sim, base.state_output)[0]
    if passes:
        assert x > 2.5 and _out(base, sim, base.contact_count_output)[0] == 0
    else:  # the chassis front stops at the wall face (x = 2.0), to a cell
        assert x + params.chassis_length / 2 == pytest.approx(2.0, abs=0.02)
        assert _out(base, sim, base.contact_count_output)[0] > 0
    assert params.circumscribed_radius == pytest.approx(math.hypot(0.42, 0.31) / 2)


def test_box_base_cannot_turn_where_its_corners_would_hit():
    params = DiffDriveBaseParams(collision="box")
    door = _door_mask(params.chassis_width + 0.04)
    base = DiffDriveBase(params, schedule=SCHEDULE, collision_free=door, initial_pose=(2.05, 0.0, 0.0))
    sim = _sim(base, [0.0, 1.0])  # turn on the spot inside the doorway
    sim.AdvanceTo(2.0)  # unblocked, 1.83 rad
    x, y, th = _out(base, sim, base.state_output)
    assert 0.0 < th < 0.5 and (x, y) == (2.05, 0.0)
    assert _out(base, sim, base.contact_count_output)[0] > 0
    with pytest.raises(ValueError, match=r"DiffDriveBaseParams.collision: expected one of disc, box"):
        DiffDriveBaseParams(collision="sphere")


def test_discrete_actions_move_exactly_a_quarter_metre_or_thirty_degrees():
    params = DiffDriveBaseParams(actions="discrete")
    base = DiffDriveBase(params, schedule=SCHEDULE, initial_pose=(1.0, 2.0, 0.0))
    sim = _sim(base, [0.5, 0.0])
    sim.AdvanceTo(3 * SCHEDULE.period - 1e-9)  # updates at 0, period, 2 period: 3 actions
    np.testing.assert_allclose(_out(base, sim, base.state_output), [1.75, 2.0, 0.0], atol=1e-12)
    assert _out(base, sim, base.odometry_output)[0] == pytest.approx(0.75)
    base.command_input.FixValue(base.GetMyContextFromRoot(sim.get_mutable_context()), [0.0, -0.3])
    sim.AdvanceTo(5 * SCHEDULE.period - 1e-9)  # 2 turns to the right
    np.testing.assert_allclose(_out(base, sim, base.state_output), [1.75, 2.0, -math.radians(60)],
                               atol=1e-12)
    np.testing.assert_allclose(_out(base, sim, base.velocity_output), [0.0, 0.0])
    # Against a wall a forward action slides or stops, as a continuous step does.
    walled = DiffDriveBase(params, schedule=SCHEDULE, collision_free=_wall_mask(),
                           initial_pose=(2.9, 1.0, 0.0))
    wsim = _sim(walled, [0.5, 0.0])
    wsim.AdvanceTo(0.0)
    assert _out(walled, wsim, walled.state_output)[0] == pytest.approx(2.9)
    assert _out(walled, wsim, walled.contact_count_output)[0] == 1
