"""dove-ref: the reference NumPy implementation of DOVE (Deep Optimistic Value Exploration).

Module map (paper equation in brackets):
    config     Config, every hyperparameter                         [Algorithm 1]
    mlp        the one network definition, forward/backward         [-]
    blocks     mlp's elementwise work in blocks, optional threads   [-]
    normalizer mean/std with a floor                                [-]
    adam       Adam as a pure function                              [Kingma & Ba]
    memory     memory D and perturbed initial conditions            [Algorithm 1]
    ensemble   M particles: model step and model learning           [eq. 1, section 5.1]
    rollout    ensemble rollouts, UCB objective, BPTT               [eqs. 2-5]
    value      optimistic value fitting                             [eq. 6]
    networks   the model, policy and value built from Config        [eqs. 1, 6]
    iteration  policy_value_step: a policy step, then value steps   [eq. 6]
    agent      DOVE: act, train                                     [Algorithm 1]
"""

from dove_ref.agent import DOVE
from dove_ref.checks import DivergenceError
from dove_ref.config import Config

__all__ = ["DOVE", "Config", "DivergenceError"]
__version__ = "0.1.0"
