"""The OdometryDrift LeafSystem: the pose the agent believes, from the base's true pose
through the wheel-odometry drift of :mod:`clue_drake.perception.odometry`. It sits
between the base (and the camera's true pose) and every system on the agent's side that
reads pose: perception and the map get the drifted camera pose, the planner, verifier
and follower the drifted robot state. Evaluation (the pose logger, the metrics) keeps
the true pose. ``build_clue_diagram`` adds it only when a drift rate is set
(``perception.odometry``), so the default diagram is unchanged."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from clue_drake.perception.odometry import OdometryDriftParams, odometry_step
from clue_drake.systems.schedule import TickSchedule

_ODOMETRY_STREAM = 7  # beside perception's streams (perception/simulated.py)


def _planar(pose) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(float(pose[2])), [float(pose[0]), float(pose[1]), 0.0])


class OdometryDrift(LeafSystem):
    """True pose -> the pose the odometry reports.

    .. pydrake_system::

        name: OdometryDrift
        input_ports:
        - robot_state
        - camera_pose
        output_ports:
        - robot_state
        - camera_pose

    - robot_state (input): the base's true [x, y, θ].
    - camera_pose (input): the camera's true pose X_WB (RigidTransform), optional.
    - robot_state (output): the estimate [x, y, θ].
    - camera_pose (output): the true camera pose moved by the same planar error,
      X_ŴB = P(estimate) P(true)⁻¹ X_WB, so that the map and the robot state agree.

    State: [estimate x, y, θ, true x, y, θ at the last update, updates so far]. It starts
    at the true pose (the agent knows where it starts, as Habitat's GPS is relative to the
    start). At each tick's "base" phase the update commits the output: the estimate moved
    by the true motion since the last update, with the errors drawn from a generator
    seeded by (``seed``, the update count). The output is computed from that state and
    the current input, so it is the same value before and after the update that commits
    it, and a robot at rest does not drift.
    """

    def __init__(self, params: OdometryDriftParams, *, seed: int, schedule: TickSchedule | None = None):
        super().__init__()
        params.validate()
        schedule = schedule or TickSchedule()
        self._params, self._seed = params, int(seed)
        self._true = self.DeclareVectorInputPort("robot_state", 3)
        self._camera = self.DeclareAbstractInputPort("camera_pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareDiscreteState(7)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(schedule.period, schedule.offset("base"), self._update)
        self.DeclareVectorOutputPort("robot_state", 3, self._calc_robot_state,
                                     prerequisites_of_calc={self.xd_ticket(),
                                                            self.input_port_ticket(self._true.get_index())})
        self.DeclareAbstractOutputPort("camera_pose", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_camera_pose)

    def _initialize(self, context, discrete_state) -> None:
        pose = self._true.Eval(context)
        discrete_state.set_value(np.concatenate([pose, pose, [0.0]]))

    def _estimate(self, context) -> np.ndarray:
        s = context.get_discrete_state(self._state).get_value()
        rng = np.random.default_rng([self._seed, _ODOMETRY_STREAM, int(s[6])])
        return odometry_step(s[:3], s[3:6], self._true.Eval(context), self._params, rng)

    def _update(self, context, discrete_state) -> None:
        s = context.get_discrete_state(self._state).get_value()
        discrete_state.set_value(np.concatenate([self._estimate(context), self._true.Eval(context),
                                                 [s[6] + 1]]))

    def _calc_robot_state(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._estimate(context))

    def _calc_camera_pose(self, context, output) -> None:
        error = _planar(self._estimate(context)) @ _planar(self._true.Eval(context)).inverse()
        output.set_value(error @ self._camera.Eval(context))

