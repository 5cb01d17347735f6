#!/usr/bin/env python3
"""Prepares a project-local PlatformIO core so `pio run` / `pio test` work without the registry.

PlatformIO normally downloads its SCons package, dev-platforms, toolchains and Unity from its
registry. Where that registry cannot be reached (this sandbox, CI, air-gapped labs) this script
fills PLATFORMIO_CORE_DIR (default: <repo>/.pio-core) and each env's .pio/libdeps with local
equivalents, so the unchanged platformio.ini builds with the same commands:

- tool-scons: a package wrapping the SCons that pip installed next to PlatformIO;
- dev-platforms from tools/pio_offline/platforms/ (native with the host gcc; ststm32 with
  Debian's arm-none-eabi-gcc), installed with `pio pkg install -g --platform file://...`;
- tools/pio_offline/unity/: a Unity-compatible runner, placed where PlatformIO looks for the
  Unity it would have fetched (owner throwtheswitch).

It is idempotent and quick when nothing changed. Online users skip it entirely (make
PIO_ONLINE=1) and get the real packages.
"""

from __future__ import annotations

import configparser
import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
HERE = REPO / "tools" / "pio_offline"

# The SCons version PlatformIO 6.1.x asks for is "~4.41101.0": 4.11.1 encoded as 4.41101.0.
SCONS_PACKAGE_VERSION = "4.41101.0"
UNITY_VERSION = "2.6.1"  # must satisfy the runner's "throwtheswitch/Unity@^2.6.1"


def fail(message: str) -> None:
    print(f"pio_offline: error: {message}", file=sys.stderr)
    sys.exit(1)


def core_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("PLATFORMIO_CORE_DIR", REPO / ".pio-core"))


def write_if_changed(path: pathlib.Path, text: str) -> None:
    if not path.is_file() or path.read_text(encoding="utf8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf8")


def piopm(kind: str, name: str, version: str, owner: str, uri: str | None = None) -> str:
    """The .piopm metadata PlatformIO writes beside every package it installs."""
    spec = {"owner": owner, "id": None, "name": name, "requirements": None, "uri": uri}
    return json.dumps({"type": kind, "name": name, "version": version, "spec": spec})


def folder_digest(folder: pathlib.Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        digest.update(str(path.relative_to(folder)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def install_scons(core: pathlib.Path) -> None:
    try:
        import SCons  # noqa: F401  (only checking that pip installed it)
    except ImportError:
        fail("SCons is not installed in this Python; run `make venv` (it installs host[dev]).")
    pkg = core / "packages" / "tool-scons"
    manifest = {
        "name": "tool-scons",
        "version": SCONS_PACKAGE_VERSION,
        "description": "SCons from PyPI, wrapped for PlatformIO by tools/pio_offline.py",
        "system": "*",
    }
    write_if_changed(pkg / "package.json", json.dumps(manifest, indent=2) + "\n")
    write_if_changed(pkg / ".piopm", piopm("tool", "tool-scons", SCONS_PACKAGE_VERSION, "platformio"))
    write_if_changed(
        pkg / "scons.py",
        "# Runs the SCons that pip installed in this interpreter.\n"
        "import sys\n\nimport SCons.Script\n\n"
        "if __name__ == '__main__':\n    sys.exit(SCons.Script.main())\n",
    )


def pio(*args: str) -> None:
    exe = pathlib.Path(sys.executable).with_name("pio")
    result = subprocess.run([str(exe), *args], capture_output=True, text=True)
    if result.returncode != 0:
        fail(f"`pio {' '.join(args)}` failed:\n{result.stdout}{result.stderr}")


def install_platforms(core: pathlib.Path) -> None:
    for source in sorted((HERE / "platforms").iterdir()):
        name = json.loads((source / "platform.json").read_text())["name"]
        stamp = core / "platforms" / f".{name}.tdcr-digest"
        digest = folder_digest(source)
        installed = core / "platforms" / name
        if installed.is_dir() and stamp.is_file() and stamp.read_text() == digest:
            continue
        if installed.is_dir():
            pio("pkg", "uninstall", "-g", "--platform", name)
        pio("pkg", "install", "-g", "--platform", source.as_uri())
        stamp.write_text(digest)


def project_envs() -> list[str]:
    config = configparser.ConfigParser(interpolation=None)
    config.read(REPO / "platformio.ini")
    return [s.split(":", 1)[1] for s in config.sections() if s.startswith("env:")]


def place_unity(envs: list[str]) -> None:
    source = HERE / "unity"
    for env in envs:
        dest = REPO / ".pio" / "libdeps" / env / "Unity"
        stamp = dest / ".tdcr-digest"
        digest = folder_digest(source)
        if stamp.is_file() and stamp.read_text() == digest:
            continue
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(source, dest)
        (dest / ".piopm").write_text(piopm("library", "Unity", UNITY_VERSION, "throwtheswitch"))
        stamp.write_text(digest)


def main() -> int:
    core = core_dir()
    core.mkdir(parents=True, exist_ok=True)
    # Keep PlatformIO from phoning home from inside the offline core.
    os.environ.setdefault("PLATFORMIO_CORE_DIR", str(core))
    os.environ.setdefault("PLATFORMIO_SETTING_ENABLE_TELEMETRY", "No")
    os.environ.setdefault("PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL", "3650")
    install_scons(core)
    install_platforms(core)
    place_unity(project_envs())
    return 0


if __name__ == "__main__":
    sys.exit(main())
