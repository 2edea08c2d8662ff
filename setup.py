"""Builds the C parts into extensions: the robot firmware (software in the loop),
vision's colour lookup, the emulated camera's pixel kernels and the planner's A*.

Everything else about the package is declared in pyproject.toml; this file exists
only because cffi's build hook is configured through setup(). The build scripts live
in native_build/, which is not a package: they run at build time only.
"""
from setuptools import setup

setup(cffi_modules=["native_build/firmware.py:ffibuilder", "native_build/kernels.py:vision_ffi",
                    "native_build/kernels.py:render_ffi",
                    "native_build/kernels.py:planner_ffi"])
