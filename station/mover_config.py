"""What moves an object through the cell for closed-loop grasping (YAML-loadable: no postponed
annotations here, pydrake's YAML reader needs the real types)."""

import dataclasses

#: The kinds of mover; "" = none (a static cell).
MOVER_KINDS = ("", "conveyor", "handover")


@dataclasses.dataclass
class MoverConfig:
    """A conveyor belt or a handing-over "hand" that carries the scenario's first object.

    kind: ``""`` (none), ``conveyor`` (a belt whose top is the surface at z = 0, moving along
      ``direction`` at ``speed``; the object rides on it by friction) or ``handover`` (an
      invisible hand holding the object at its centre through a compliant grip, wandering in
      a random walk of at most ``speed`` within ``walk_radius`` of ``start``, letting go when
      the pipeline says the gripper holds it).
    speed: belt speed, or the hand's largest speed [m/s].
    start: conveyor: [x, y] where the object's bottom centre starts on the belt; handover:
      [x, y, z] where the hand holds the object's centre at first [m, W].
    direction: conveyor: [dx, dy] of the belt's motion in the table plane (normalized here).
    start_time: simulated seconds after the episode starts before the motion begins [s].
    walk_radius: handover: how far the hand wanders from ``start`` [m].
    walk_period: handover: how often the walk picks a new random velocity [s].
    belt_width: conveyor: the belt's width across its motion [m].
    belt_friction: conveyor: the belt's Coulomb friction coefficient.
    grip_frequency: handover: the natural frequency of the hand's compliant grip, in
      translation and rotation, critically damped [rad/s] (stiffnesses = the object's mass
      and smallest moment of inertia x this squared; the object sags g / this^2 in it).
    """

    kind: str = ""
    speed: float = 0.05
    start: list[float] = dataclasses.field(default_factory=lambda: [0.5, -0.3])
    direction: list[float] = dataclasses.field(default_factory=lambda: [0.0, 1.0])
    start_time: float = 0.5
    walk_radius: float = 0.08
    walk_period: float = 0.5
    belt_width: float = 0.6
    belt_friction: float = 0.8
    grip_frequency: float = 50.0
