"""Builds the C parts into extensions: the robot firmware (software in the loop),
vision's colour lookup and the emulated camera's pixel kernels.

Everything else about the package is declared in pyproject.toml; this file exists
only because cffi's build hook is configured through setup().
"""
from setuptools import setup

setup(cffi_modules=["firmware/build_ffi.py:ffibuilder", "services/build_kernels.py:vision_ffi",
                     "services/build_kernels.py:render_ffi"])
