"""Learning the reward from critiques: the likelihood, BIRL's PolicyWalk, the reward learners."""
