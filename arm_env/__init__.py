"""ArmHoldingRod: a planar three-segment arm holding a rod, as a Gymnasium environment.

Importing this package registers ``ArmHoldingRod-v0`` with Gymnasium.
"""

from arm_env.params import ArmParams
from arm_env.registration import register_envs
from arm_env.tasks import TASK_NAMES, Task, make_task, sample_task

__all__ = ["ArmParams", "Task", "TASK_NAMES", "make_task", "sample_task"]
__version__ = "0.1.0"

register_envs()
