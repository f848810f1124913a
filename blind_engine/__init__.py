"""BLIND's algorithm: TrajOpt and Guided TrajOpt, the task model, BIRL and Algorithm 1.

Pure computation: no zenoh, sapien, msgpack, files or user input. Inputs are typed configs and
arrays; outputs are result dataclasses.
"""
