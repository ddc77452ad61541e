"""Gait learning: Q-networks (dueling, branching dueling) and a general DQN agent.

The gait environment, training loop and shipped policies follow (issue 5).
"""

from hexplan.rl.dqn import DQNAgent, DQNConfig, ReplayBuffer, TrainingLog
from hexplan.rl.networks import BranchingDuelingQNetwork, DuelingQNetwork, GaitEncoder, mlp

__all__ = [
    "BranchingDuelingQNetwork",
    "DQNAgent",
    "DQNConfig",
    "DuelingQNetwork",
    "GaitEncoder",
    "ReplayBuffer",
    "TrainingLog",
    "mlp",
]
