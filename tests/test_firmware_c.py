"""Checks of the firmware's C sources that the C unit tests do not make.

The C unit tests themselves run once, with their own runner: `make -C firmware test`
(the README's test command), which also compile-checks the robot's HAL against the
RoBIOS stub. The source lists are firmware/sources.mk, the Makefile's own.
"""
from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"


def _load_cbuild():
    """native_build/cbuild.py, the build scripts' helper (not an installed module)."""
    path = Path(__file__).resolve().parents[1] / "native_build" / "cbuild.py"
    spec = importlib.util.spec_from_file_location("native_build_cbuild", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SOURCES = _load_cbuild().make_lists(FIRMWARE / "sources.mk")   # as the cffi build reads it
FIRMWARE_SOURCES = SOURCES["FIRMWARE_SOURCES"]

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


def test_source_lists_name_every_c_file_once():
    listed = FIRMWARE_SOURCES + SOURCES["ROBIOS_SOURCES"] + SOURCES["TEST_SOURCES"]
    assert len(set(listed)) == len(listed), listed
    on_disk = {str(p.relative_to(FIRMWARE)) for folder in ("src", "host", "robios", "tests")
               for p in (FIRMWARE / folder).glob("*.c")}
    assert set(listed) == on_disk


@needs_gcc
def test_firmware_sources_compile_clean_without_optimisation(tmp_path):
    # -O0 and -O2 (make test) warn about different things; the robot build uses its own flags.
    objects = []
    for source in FIRMWARE_SOURCES:
        obj = tmp_path / (Path(source).stem + ".o")
        built = subprocess.run(["gcc", "-std=c99", "-O0", "-Wall", "-Wextra", "-Werror", "-pedantic",
                                "-Iinclude", "-c", source, "-o", str(obj)],
                               cwd=FIRMWARE, capture_output=True, text=True)
        assert built.returncode == 0, built.stderr
        objects.append(obj)
    assert all(o.exists() for o in objects)


def test_no_mutable_globals_in_firmware_core():
    # Several robots live in one process: all state must be in fw_state_t / struct hal.
    pattern = re.compile(r"^(?!static\s+const|typedef|extern|\s|#|/|\*|})[A-Za-z_][^;(]*\b\w+\s*(=[^;]*)?;",
                         re.MULTILINE)
    for source in FIRMWARE_SOURCES:
        text = (FIRMWARE / source).read_text()
        text = re.sub(r"/\*.*?\*/", "", text, flags=re.DOTALL)
        assert not pattern.findall(text), f"{source} has file-scope variables"
        assert not re.search(r"^static\s+(?!const)(?!\w+\s*\**\s*\w+\s*\()", text, re.MULTILINE), source
