"""Walker model: parameters from mass and height, the kinematic tree, the four phase chains."""
from .names import PHASES, JOINT_NAMES, KEY_POINTS, phase_id, phase_name  # noqa: F401
from .parameters import WalkerParameters  # noqa: F401
from .tree import WalkerModel, PhaseChain  # noqa: F401
