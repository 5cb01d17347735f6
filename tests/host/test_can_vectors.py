"""The C transport (firmware/core/can_transport.c) against tests/vectors/can_frames.json, built with gcc."""

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_c_transport_matches_golden_vectors(tmp_path):
    assert shutil.which("gcc"), "gcc is needed to check the C side (apt-get install -y gcc)"
    header_dir = REPO / "build" / "can_vectors"
    subprocess.run([sys.executable, str(REPO / "tools" / "can_vectors.py"), "--c-header",
                    str(header_dir / "can_vectors.h")], check=True)
    unity = REPO / "tools" / "pio_offline" / "unity" / "src"
    exe = tmp_path / "test_can_vectors"
    subprocess.run(["gcc", "-std=c11", "-Wall", "-Wextra", "-Werror", f"-I{REPO / 'firmware'}",
                    f"-I{header_dir}", f"-I{unity}", str(REPO / "tests" / "can_vectors" / "test_can_vectors.c"),
                    str(REPO / "firmware" / "core" / "can_transport.c"), str(unity / "unity.c"), "-o", str(exe)],
                   check=True)
    result = subprocess.run([str(exe)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "5 Tests 0 Failures 0 Ignored" in result.stdout
