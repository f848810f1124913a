"""Algorithm 1: candidates and critiques, guidance search, and the episode loop."""
