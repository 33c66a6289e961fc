"""The Jackal's kinematic differential-drive base: how the agent moves (the paper's
Habitat agent steps 0.2 m or turns 30°, §V-D; its real robot is a Clearpath Jackal,
§VI-D). Commanded (v, ω) in, planar pose out, limited like the real robot and kept out
of obstacles by a navigable-cell mask.

The base is not simulated dynamically. Each period it integrates the unicycle model
``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` exactly over short sub-steps, with v and ω
slewed towards the clamped command at the acceleration limits.

Contact rule (SLIDE), for ``collision``:

- ``disc`` (Habitat's, the default): the robot centre may only lie in cells that are
  True in ``collision_free`` (a navigable mask already inflated by the robot radius);
  heading always turns.
- ``box``: the Jackal's chassis box (``chassis_length`` x ``chassis_width``, rotating
  with the base) may only cover cells that are True in ``collision_free`` (the
  obstacle-free cells, not inflated); a turn that would hit is not made either.

A sub-step whose motion is blocked is replaced by its x-only, else its y-only
component, else no translation. A period with any blocked sub-step counts as one
contact, as Habitat counts a collided step. With ``stop_on_contact`` (the default) the
contact then stops the base for the rest of the period, as a bumper stops a robot
(v = ω = 0; the next command starts from rest): that stop is no navigation command,
and the Jackal's own velocity controller brakes at up to 20 m/s², from 0.5 m/s within
half a sub-step, so the gentle ``max_accel`` does not apply to it. Without it a slide
keeps the wheel speed v and only a full stop stalls it to 0, so the base carried its
speed into the obstacle for the next tick too while slewing to the recovery's reverse
(docs/verification.md, "The bumper's stop and standing off").

``actions: discrete`` is Habitat's action space instead of (v, ω) per tick: each update
makes one action, forward ``forward_step`` (0.25 m) or turn ``turn_step`` (30°) towards
the commanded ω, or none when the command is zero (see ``_discrete_action``), under
the same contact rule; ``velocity`` then reads 0.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, DiagramBuilder, InputPort, LeafSystem

from clue_drake.core.grid import GridLayer
from clue_drake.core.kinematics import FootprintFreeSpace, FreeSpace, integrate_unicycle, wrap_angle
from clue_drake.systems.schedule import TickSchedule


@dataclass
class DiffDriveBaseParams:
    """Limits of the base. Speed limits are the Jackal's (Clearpath: 2.0 m/s, 4.0 rad/s;
    docs/architecture.md, "The robot"). The acceleration limits are our choice of a smooth indoor motion
    for a robot carrying a camera mast, not Clearpath figures."""

    max_speed: float = 2.0  # m/s, |v| bound
    max_yaw_rate: float = 4.0  # rad/s, |ω| bound
    max_accel: float = 1.0  # m/s², |dv/dt| bound
    max_yaw_accel: float = 3.0  # rad/s², |dω/dt| bound
    substep: float = 0.05  # s, longest integration step inside one update period
    collision: str = "disc"  # "disc" (Habitat-comparable) or "box" (the chassis, see above)
    chassis_length: float = 0.420  # m, the chassis box of models/jackal.sdf
    chassis_width: float = 0.310  # m
    actions: str = "continuous"  # "continuous" (v, ω) per tick or "discrete" (Habitat's)
    forward_step: float = 0.25  # m, Habitat ObjectNav's MOVE_FORWARD
    turn_step: float = math.radians(30.0)  # rad, Habitat ObjectNav's TURN_LEFT/RIGHT
    stop_on_contact: bool = True  # a contact stops the base at once (see above)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError on a bad field (also for values loaded from YAML)."""
        for name in ("max_speed", "max_yaw_rate", "max_accel", "max_yaw_accel", "substep",
                     "chassis_length", "chassis_width", "forward_step", "turn_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"DiffDriveBaseParams.{name} must be a positive number, got {value!r}")
        if not isinstance(self.stop_on_contact, bool):
            raise ValueError(f"DiffDriveBaseParams.stop_on_contact must be true or false, got {self.stop_on_contact!r}")
        for name, allowed in (("collision", ("disc", "box")), ("actions", ("continuous", "discrete"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"DiffDriveBaseParams.{name}: expected one of {', '.join(allowed)}, "
                                 f"got {getattr(self, name)!r}")

    @property
    def circumscribed_radius(self) -> float:
        """Half the chassis diagonal: the disc the box sweeps turning on the spot."""
        return math.hypot(self.chassis_length, self.chassis_width) / 2


BaseState = namedview("BaseState", ["x", "y", "theta", "v", "omega", "path_length", "contacts"])
"""The base's one discrete state vector, by name."""


class DiffDriveBase(LeafSystem):
    """Kinematic differential-drive base with speed, acceleration and contact limits.

    Ports:

    - ``command`` (2): desired [v (m/s), ω (rad/s)]; read only at updates, so no output
      depends on it directly (no algebraic loop through a controller).
    - ``robot_state`` (3): pose [x, y, θ] in the world (m, rad); feed this to
      ``AddJackalWithCamera``'s ``pose_input`` to move the robot's geometry.
    - ``velocity`` (2): current [v, ω] after the speed, acceleration and stall limits
      and the stop on contact.
    - ``odometry`` (1): path length driven so far (m), the L of SPL.
    - ``contact_count`` (1): number of update periods in which some sub-step was blocked.

    State: one discrete vector [x, y, θ, v, ω, path_length, contacts] updated at the
    schedule's "base" phase, every tick starting at t = 0 (``Simulator.AdvanceTo(T)``
    does not apply the update at exactly T); each update integrates one period.
    """

    def __init__(self, params: DiffDriveBaseParams | None = None,
                 schedule: TickSchedule | None = None,
                 collision_free: GridLayer | None = None, initial_pose=(0.0, 0.0, 0.0)):
        super().__init__()
        self.params = params or DiffDriveBaseParams()
        self.params.validate()
        schedule = schedule or TickSchedule()
        self.period = float(schedule.period)
        self._n_sub = max(1, math.ceil(self.period / self.params.substep - 1e-9))
        if collision_free is None:
            self._free = None
        elif self.params.collision == "box":
            self._free = FootprintFreeSpace(collision_free, self.params.chassis_length,
                                            self.params.chassis_width)
        else:
            self._free = FreeSpace(collision_free)
        self._initial = self._checked_pose(initial_pose)

        self.command_input = self.DeclareVectorInputPort("command", 2)
        x0 = BaseState.Zero()
        x0.x, x0.y, x0.theta = self._initial
        self._state_index = self.DeclareDiscreteState(x0[:])
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, schedule.offset("base"), self._update)
        deps = {self.xd_ticket()}
        self.state_output = self.DeclareVectorOutputPort(
            "robot_state", 3, self._slice_out(["x", "y", "theta"]), prerequisites_of_calc=deps)
        self.velocity_output = self.DeclareVectorOutputPort(
            "velocity", 2, self._slice_out(["v", "omega"]), prerequisites_of_calc=deps)
        self.odometry_output = self.DeclareVectorOutputPort(
            "odometry", 1, self._slice_out(["path_length"]), prerequisites_of_calc=deps)
        self.contact_count_output = self.DeclareVectorOutputPort(
            "contact_count", 1, self._slice_out(["contacts"]), prerequisites_of_calc=deps)

    def _checked_pose(self, pose) -> np.ndarray:
        pose = np.asarray(pose, dtype=float).reshape(-1)
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise ValueError(f"DiffDriveBase: pose must be finite [x, y, theta], got {pose.tolist()}")
        if self._free is not None and not self._pose_free(pose):
            raise ValueError(f"DiffDriveBase: pose {pose.tolist()} is not in a collision-free cell")
        return pose

    def set_pose(self, context, pose) -> None:
        """Places the base at ``pose`` [x, y, θ] at rest, keeping odometry and contacts."""
        s = BaseState(context.get_discrete_state(self._state_index).get_value().copy())
        s.x, s.y, s.theta = self._checked_pose(pose)
        s.v = s.omega = 0.0
        context.SetDiscreteState(self._state_index, s[:])

    def _slice_out(self, names):
        indices = [BaseState.get_fields().index(n) for n in names]

        def calc(context, output: BasicVector):
            output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[indices])
        return calc

    def _update(self, context, discrete_state):
        s = BaseState(context.get_discrete_state(self._state_index).get_value().copy())
        p = self.params
        v_cmd, w_cmd = self.command_input.Eval(context)
        v_cmd = float(np.clip(v_cmd, -p.max_speed, p.max_speed))
        w_cmd = float(np.clip(w_cmd, -p.max_yaw_rate, p.max_yaw_rate))
        pose, v, w = np.array([s.x, s.y, s.theta]), s.v, s.omega
        blocked = False
        if p.actions == "discrete":
            steps, v, w = [self._discrete_action(pose, v_cmd, w_cmd)], 0.0, 0.0
        else:
            steps, dt = [], self.period / self._n_sub
        for k in range(len(steps) or self._n_sub):
            if steps:
                new = steps[k]
            else:
                v += float(np.clip(v_cmd - v, -p.max_accel * dt, p.max_accel * dt))
                w += float(np.clip(w_cmd - w, -p.max_yaw_accel * dt, p.max_yaw_accel * dt))
                new = integrate_unicycle(pose, v, w, dt)
            if self._free is not None and not self._motion_free(pose, new):
                blocked = True
                new = self._slide(pose, new)
                if np.array_equal(new[:2], pose[:2]):
                    v = 0.0  # stalled against the obstacle; without the stop a slide keeps its wheel speed
            s.path_length += float(np.hypot(*(new[:2] - pose[:2])))
            pose = new
            if blocked and p.stop_on_contact:
                v = w = 0.0
                break
        s.x, s.y, s.theta = pose
        s.v, s.omega = v, w
        s.contacts += blocked
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(s[:])

    def _discrete_action(self, pose, v_cmd: float, w_cmd: float) -> np.ndarray:
        """The pose after one Habitat action chosen from the (v, ω) command: a turn
        when the command would turn more than half a turn step over one forward step
        (or turns on the spot), else forward when v > 0, else none."""
        p = self.params
        if w_cmd != 0.0 and (v_cmd <= 0.0 or abs(w_cmd) * p.forward_step / v_cmd > p.turn_step / 2):
            return np.array([pose[0], pose[1], wrap_angle(pose[2] + math.copysign(p.turn_step, w_cmd))])
        if v_cmd > 0.0:
            return np.array([pose[0] + p.forward_step * math.cos(pose[2]),
                             pose[1] + p.forward_step * math.sin(pose[2]), pose[2]])
        return np.array(pose, dtype=float)

    def _pose_free(self, pose) -> bool:
        return self._free.pose(pose) if self.params.collision == "box" else self._free.point(pose[:2])

    def _motion_free(self, a, b) -> bool:
        return self._free.motion(a, b) if self.params.collision == "box" else self._free.segment(a[:2], b[:2])

    def _slide(self, a, b) -> np.ndarray:
        """x-only, else y-only translation; with the box, at the new heading if that is
        free, else at the old one."""
        headings = (b[2], a[2]) if self.params.collision == "box" else (b[2],)
        for th in headings:
            for candidate in ((b[0], a[1], th), (a[0], b[1], th), (a[0], a[1], th)):
                if self._motion_free(a, np.array(candidate)):
                    return np.array(candidate)
        return a.copy()


def AddDiffDriveBase(*, builder: DiagramBuilder, params: DiffDriveBaseParams | None = None,
                     schedule: TickSchedule | None = None, collision_free: GridLayer | None = None,
                     initial_pose=(0.0, 0.0, 0.0), pose_input: InputPort | None = None,
                     name: str = "diff_drive_base") -> DiffDriveBase:
    """Adds a named :class:`DiffDriveBase`; connects its "robot_state" to ``pose_input``
    (e.g. ``JackalHandles.pose_input``) when given."""
    base = builder.AddNamedSystem(name, DiffDriveBase(params, schedule, collision_free, initial_pose))
    if pose_input is not None:
        builder.Connect(base.state_output, pose_input)
    return base
