"""The compiled kernels: the reward learner's DP, distance-field queries, batched kinematics,
self-collision bounds and the sampler's clearance check; the rest of the package is in
pyproject.toml."""

from pybind11.setup_helpers import Pybind11Extension
from setuptools import setup

setup(
    ext_modules=[
        Pybind11Extension(
            name,
            [source],
            depends=["blind_engine/map/field.hpp", "blind_engine/robot/chain.hpp"],
            cxx_std=17,
            extra_compile_args=["-O3"],
        )
        for name, source in (
            ("blind_engine.learning._dp", "blind_engine/learning/_dp.cpp"),
            ("blind_engine.map._field", "blind_engine/map/_field.cpp"),
            ("blind_engine.robot._kinematics", "blind_engine/robot/_kinematics.cpp"),
            ("blind_engine.robot._self_collision", "blind_engine/robot/_self_collision.cpp"),
            ("blind_engine.trajopt._clearance", "blind_engine/trajopt/_clearance.cpp"),
        )
    ]
)
