"""The C core's own unit tests, its portability rules (no heap, no OS, no globals, single
precision) and the Cortex-M7 and Teensy builds, when those compilers are installed."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from firmware_build import FIRMWARE, OUT, build

#: Per-tile RAM budget (issue 9: a Teensy 4.0 has 1 MB; one tile per board).
RAM_BUDGET = 64 * 1024
CORE = [*sorted((FIRMWARE / "core").glob("*.c")), FIRMWARE / "core/generated/tn_catalogue.c"]
#: The core's headers: their macros and inline code are compiled into every file that uses them.
CORE_HEADERS = [
    *sorted((FIRMWARE / "core").glob("*.h")),
    *sorted(FIRMWARE.glob("core/generated/*.h")),
]


def test_c_unit_tests_pass() -> None:
    out = build("test-core") / "test_core"
    run = subprocess.run([str(out)], capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 0, run.stdout
    assert re.fullmatch(r"\d+ passed, 0 failed", run.stdout.strip().splitlines()[-1])


def test_core_uses_no_heap_no_os_and_no_double() -> None:
    banned = re.compile(
        r"\b(malloc|calloc|realloc|free|printf|fprintf|fopen|pthread_\w+|sleep|usleep|time)\s*\("
        r"|\bdouble\b|#include <(stdio|stdlib|pthread|unistd)\.h>"
    )
    assert CORE_HEADERS
    for path in [*CORE, *CORE_HEADERS]:
        text = re.sub(r"/\*.*?\*/", "", path.read_text(encoding="utf-8"), flags=re.S)
        found = banned.search(text)
        assert found is None, f"{path.name}: {found.group(0) if found else ''}"


def _arm_size() -> dict[str, int]:
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi)")
    build("arm")
    run = subprocess.run(
        ["arm-none-eabi-size", "-A", str(OUT / "arm" / "tile.elf")],
        capture_output=True,
        text=True,
        check=True,
    )
    sizes = {}
    for line in run.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def test_cortex_m7_image_fits_the_ram_budget() -> None:
    sizes = _arm_size()
    static_ram = sizes[".data"] + sizes[".bss"]
    assert static_ram < RAM_BUDGET, static_ram
    assert sizes[".text"] < 256 * 1024


def test_cortex_m7_core_objects_have_no_globals_and_no_double_arithmetic() -> None:
    _arm_size()
    objects = sorted((OUT / "arm" / "core").rglob("*.o"))
    assert objects
    run = subprocess.run(
        ["arm-none-eabi-size", *map(str, objects)], capture_output=True, text=True, check=True
    )
    for line in run.stdout.splitlines()[1:]:
        text, data, bss = (int(x) for x in line.split()[:3])
        assert (data, bss) == (0, 0), line  # one struct per tile: no state outside it
        assert text > 0
    for obj in objects:
        dis = subprocess.run(
            ["arm-none-eabi-objdump", "-d", str(obj)], capture_output=True, text=True, check=True
        ).stdout
        assert not re.search(r"\.f64|__aeabi_d|__aeabi_[fil]2d", dis), obj.name


def test_teensy_glue_compiles_against_the_api_stubs() -> None:
    if shutil.which("c++") is None:
        pytest.skip("no C++ compiler (c++) on PATH")
    proc = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), f"OUT={OUT}", "teensy-check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "teensy glue:" in proc.stdout
