"""BLIND and the baselines of Tables I and II: their world, followers, G_exp problems, registry."""
