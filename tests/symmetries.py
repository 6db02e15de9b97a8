"""The arm's symmetries without gravity or friction, as transformations of a task (shared by the tests of the
expert's library and of the plan library): a rotation of the base, the mirror and a time scaling map an optimal
motion onto an optimal motion (torques / scale^2, energy / scale^3, mirrored torques negated)."""

from rr_env import Task


def transformed(task: Task, rotate: float = 0.0, mirror: bool = False, scale: float = 1.0) -> Task:
    """``task`` mirrored (every angle and velocity negated), turned by ``rotate`` about the base (theta1 and its
    target) and ``scale`` times as long (velocities / scale)."""
    s = -1.0 if mirror else 1.0
    x0 = (s * task.x0[0] + rotate, s * task.x0[1], s * task.x0[2] / scale, s * task.x0[3] / scale)
    xf = tuple(
        None if v is None else (s * v + (rotate if i == 0 else 0.0)) / (scale if i >= 2 else 1.0)
        for i, v in enumerate(task.xf)
    )
    return Task(x0, xf, task.T * scale, task.N)
