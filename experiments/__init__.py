"""Experiments: the thesis's reproduction (chapters 3 and 5), installed as ``pivot_gym.experiments``."""
