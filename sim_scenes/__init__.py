"""The simulated world: Fetch model, Box and Stove scenes and their variations, sensing, truth."""
