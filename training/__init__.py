"""training: behaviour cloning and PPO agents benchmarked against the expert (see the training issue)."""
