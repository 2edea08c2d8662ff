"""Compile the firmware's C unit tests with gcc (warnings are errors) and run them."""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
FIRMWARE_SOURCES = ["src/crc16.c", "src/protocol.c", "src/pi.c", "src/firmware.c", "host/hal_host.c"]
TEST_SOURCES = sorted(str(p.relative_to(FIRMWARE)) for p in (FIRMWARE / "tests").glob("*.c"))
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


def _compile(out: Path, sources: list[str], extra: list[str] = ()) -> subprocess.CompletedProcess:
    return subprocess.run(["gcc", *CFLAGS, *extra, "-Iinclude", "-Itests", "-o", str(out),
                           *sources, "-lm"], cwd=FIRMWARE, capture_output=True, text=True)


def test_c_unit_tests_pass(tmp_path):
    binary = tmp_path / "firmware_tests"
    built = _compile(binary, FIRMWARE_SOURCES + TEST_SOURCES)
    assert built.returncode == 0, built.stderr
    assert built.stderr == "", built.stderr
    run = subprocess.run([str(binary)], capture_output=True, text=True, timeout=30)
    print(run.stdout)
    last = run.stdout.strip().splitlines()[-1]
    match = re.fullmatch(r"(\d+) passed, (\d+) failed", last)
    assert match, last
    passed, failed = int(match[1]), int(match[2])
    assert failed == 0, run.stdout
    assert passed >= 30
    assert run.returncode == 0


def test_firmware_sources_compile_clean_without_optimisation(tmp_path):
    # -O0 and -O2 warn about different things; the robot build uses its own flags.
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
