"""Training: the PettingZoo environment over the episode stepper and the curriculum trainer (issue 8)."""
