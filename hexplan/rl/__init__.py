"""Gait learning (paper §2.2): the gymnasium environment, Q-networks (dueling, branching
dueling), a general DQN agent, training, evaluation and the shipped policies.

``HexapodGaitEnv`` is registered with gymnasium as ``hexplan/HexapodGait-v0``;
``HexapodGaitVectorEnv`` steps N of them as one batch.
"""

import gymnasium as _gym

from hexplan.rl.dqn import DQNAgent, DQNConfig, ReplayBuffer, TrainingLog
from hexplan.rl.env import (
    RISER_HEIGHT,
    RISER_RADIUS,
    GaitEnvConfig,
    HexapodGaitEnv,
    ObservationLayout,
    RewardConfig,
    action_mask,
    action_to_gait,
    gait_observation,
    gait_to_action,
    riser_cells,
)
from hexplan.rl.networks import (
    BranchingDuelingQNetwork,
    DuelingQNetwork,
    GaitEncoder,
    GaitQEnsemble,
    GaitQNetwork,
    mlp,
)
from hexplan.rl.policy import GaitPolicy, load_policy, shipped_policies
from hexplan.rl.vector import HexapodGaitVectorEnv

if "hexplan/HexapodGait-v0" not in _gym.registry:
    _gym.register("hexplan/HexapodGait-v0", entry_point="hexplan.rl.env:HexapodGaitEnv")

__all__ = [
    "RISER_HEIGHT",
    "RISER_RADIUS",
    "BranchingDuelingQNetwork",
    "DQNAgent",
    "DQNConfig",
    "DuelingQNetwork",
    "GaitEncoder",
    "GaitEnvConfig",
    "GaitPolicy",
    "GaitQEnsemble",
    "GaitQNetwork",
    "HexapodGaitEnv",
    "HexapodGaitVectorEnv",
    "ObservationLayout",
    "ReplayBuffer",
    "RewardConfig",
    "TrainingLog",
    "action_mask",
    "action_to_gait",
    "gait_observation",
    "gait_to_action",
    "load_policy",
    "mlp",
    "riser_cells",
    "shipped_policies",
]
