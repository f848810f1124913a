"""The discrete task model: the experience graph, the workspace grid and their edge features."""
