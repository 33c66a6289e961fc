"""Wheel-odometry drift (issue 12): what the agent believes its pose is, when it knows it
only by integrating its wheels. Pure numpy; the
:class:`~clue_drake.systems.odometry.OdometryDrift` system puts it between the base's
true pose and every reader of pose on the agent's side.

**Off by default** (every rate 0): Habitat ObjectNav gives the agent an exact GPS +
compass, and results stay comparable with it. Turned on, each tick's true motion is
split as the odometry motion model of Thrun, Burgard & Fox, *Probabilistic Robotics*
(2005), §5.4 splits it: a turn δ_rot1 towards the direction driven, a straight δ_trans,
a turn δ_rot2 to the final heading. The agent's estimate moves by the same three steps,
each with a zero-mean Gaussian error whose σ grows with the motion::

    σ_rot1 = hypot(heading_per_rad · δ_rot1, heading_per_m · δ_trans)
    σ_trans = translation_per_m · |δ_trans|
    σ_rot2 = hypot(heading_per_rad · δ_rot2, heading_per_m · δ_trans)

(the book's α1..α3, as standard deviations per radian and per metre rather than
variances; its α4, translation error per radian turned, is left out). So the error of a
drive of n equal ticks grows as √n times one tick's σ, and standing still adds none.
Backwards motion is a negative δ_trans (the direction of a reversing drive is behind
the robot, not a half turn). The rates are the user's to set; the docs give an order of
magnitude (docs/perception.md, "Odometry drift").
"""

import math
from dataclasses import dataclass

import numpy as np

# Below this step (m) the direction driven is undefined: the motion is a turn only.
_MIN_TRANSLATION = 1e-9


@dataclass
class OdometryDriftParams:
    """σ of the odometry's errors per unit of motion (module docstring); all 0 = exact."""

    translation_per_m: float = 0.0
    """σ of the distance error, as a share of the distance driven (0.02: 2 cm per metre)."""
    heading_per_rad: float = 0.0
    """σ of the heading error per radian turned (rad / rad)."""
    heading_per_m: float = 0.0
    """σ of the heading error per metre driven (rad / m)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (YAML loading skips __post_init__)."""
        for name in ("translation_per_m", "heading_per_rad", "heading_per_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"OdometryDriftParams.{name}: must be finite and >= 0, got {value!r}")

    @property
    def enabled(self) -> bool:
        return any(v > 0 for v in (self.translation_per_m, self.heading_per_rad, self.heading_per_m))


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def odometry_step(estimate, previous, current, params: OdometryDriftParams,
                  rng: np.random.Generator) -> np.ndarray:
    """The estimate [x, y, θ] after the robot moved from true pose ``previous`` to
    ``current`` (both [x, y, θ]), from the estimate before it (module docstring). Draws
    three standard normals from ``rng``, always, so that a seeded generator gives one
    answer however far the robot moved. With every rate 0 it is ``current`` exactly."""
    if not params.enabled:
        return np.array(current, dtype=float)
    x, y, theta = (float(v) for v in estimate)
    dx, dy = float(current[0]) - float(previous[0]), float(current[1]) - float(previous[1])
    turn = _wrap(float(current[2]) - float(previous[2]))
    trans = math.hypot(dx, dy)
    if trans < _MIN_TRANSLATION:
        trans, rot1 = 0.0, 0.0
    else:
        rot1 = _wrap(math.atan2(dy, dx) - float(previous[2]))
        if abs(rot1) > math.pi / 2:  # driven backwards
            trans, rot1 = -trans, _wrap(rot1 + math.pi)
    rot2 = _wrap(turn - rot1)
    p = params
    sigmas = (math.hypot(p.heading_per_rad * rot1, p.heading_per_m * trans),
              p.translation_per_m * abs(trans),
              math.hypot(p.heading_per_rad * rot2, p.heading_per_m * trans))
    n_rot1, n_trans, n_rot2 = rng.standard_normal(3) * sigmas
    heading = theta + rot1 + n_rot1
    trans += n_trans
    # The heading is not wrapped: it follows the base's own angle, turn for turn.
    return np.array([x + trans * math.cos(heading), y + trans * math.sin(heading),
                     heading + rot2 + n_rot2])
