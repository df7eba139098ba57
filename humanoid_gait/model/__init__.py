"""Walker model: parameters from mass and height, the kinematic tree, the gait phases and their chains."""
from .names import JOINT_NAMES, KEY_POINTS  # noqa: F401
from .phases import PHASE, PHASES, Phase, phase_id, phase_name  # noqa: F401
from .parameters import WalkerParameters  # noqa: F401
from .tree import WalkerModel, PhaseChain  # noqa: F401
