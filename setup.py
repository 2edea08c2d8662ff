"""Builds the robot firmware's C code into a host extension (software in the loop).

Everything else about the package is declared in pyproject.toml; this file exists
only because cffi's build hook is configured through setup().
"""
from setuptools import setup

setup(cffi_modules=["firmware/build_ffi.py:ffibuilder"])
