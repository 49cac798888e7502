"""Learned agents: PPO/SAC training, a shared evaluation path, and the benchmark table."""
