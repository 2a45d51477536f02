"""Controllers: the speed-gradient adaptive law of the paper (Section 3) and baselines."""
