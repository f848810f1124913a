"""Front ends: the `blind` CLI, critics (oracle and console), evaluation and benchmarks."""
