"""DDPG (Lillicrap et al. 2015) as sfujim/TD3's OurDDPG.py: one critic, actor every step,
targets every step. The EBP paper's Table lists DDPG with target policy noise N(0, 0.2) clipped at
0.5, so that is the default (docs/choices.md); `policy_noise=0` gives OurDDPG exactly."""
from algorithms.td3 import HYPERPARAMS as TD3_HYPERPARAMS
from algorithms.td3 import TD3

HYPERPARAMS = {
    **TD3_HYPERPARAMS,
    "n_critics": (1, "number of critics: DDPG has one", ">= 1"),
    "policy_freq": (1, "policy update frequency d: actor and targets every critic step", ">= 1"),
    "start_steps": (25_000, "uniform random actions before the policy acts", ">= 0"),
}


class DDPG(TD3):
    """With one critic, TD3's min over critics is that critic, and -Q_1 is DDPG's actor loss."""

    HYPERPARAMS = HYPERPARAMS
