"""Build step of the tdcr wheel: generates the dialect module and the parameter table into the package.

`pip wheel host/` (or `python -m build --wheel host/`) from a checkout runs this: the mavgen
Python module of protocol/tdcr.xml (protocol/generate.py, the same generator `make protocol`
runs) and the firmware's parameter table (firmware/core/params.h with the meanings of
docs/firmware.md) are written into tdcr/_generated/ of the wheel only, never into the source
tree. An editable install (`make venv`) skips this: a checkout generates into build/ at run time.
"""

import pathlib
import shutil
import sys
import tempfile

from setuptools import setup
from setuptools.command.build_py import build_py

HOST = pathlib.Path(__file__).resolve().parent
REPO = HOST.parent
INPUTS = ("protocol/generate.py", "protocol/tdcr.xml", "firmware/core/params.h", "docs/firmware.md")


def _load_generator():
    import importlib.util
    spec = importlib.util.spec_from_file_location("tdcr_protocol_generate", REPO / "protocol" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def generate_into(target: pathlib.Path) -> None:
    missing = [name for name in INPUTS if not (REPO / name).is_file()]
    if missing:
        raise SystemExit(f"tdcr's wheel is built from a checkout: {', '.join(missing)} must be beside "
                         f"host/ (looked in {REPO}); run `pip wheel host/` or `python -m build --wheel host/` "
                         f"in the checkout (an sdist does not carry them)")
    target.mkdir(parents=True, exist_ok=True)
    generator = _load_generator()
    import xmlcheck  # beside generate.py, put on sys.path by it
    with tempfile.TemporaryDirectory(prefix="tdcr-wheel-") as scratch:
        out = pathlib.Path(scratch) / "mavlink"
        try:
            generator.ensure(out=out, force=True)
        except xmlcheck.DialectError as err:
            raise SystemExit(f"protocol/tdcr.xml is invalid: {err}") from None
        shutil.copyfile(out / "python" / "tdcr.py", target / "tdcr.py")
    (target / "__init__.py").write_text('"""Generated when the wheel was built (host/setup.py); never committed."""\n')
    sys.path.insert(0, str(HOST))  # the package's own table reader, stdlib only
    try:
        from tdcr import paramtable
        table = paramtable.from_sources((REPO / paramtable.PARAMS_H).read_text(),
                                        (REPO / paramtable.FIRMWARE_DOC).read_text())
    finally:
        sys.path.remove(str(HOST))
    (target / paramtable.PACKAGED_TABLE).write_text(paramtable.to_json(table) + "\n")


class BuildPyWithGenerated(build_py):
    """build_py, then the generated files into the built package (not for editable installs)."""

    def run(self):
        package = pathlib.Path(self.build_lib) / "tdcr"
        if not self.editable_mode:
            # An in-tree build reuses host/build/lib: start from nothing, or a module deleted from
            # the source would still ship.
            shutil.rmtree(package, ignore_errors=True)
        super().run()
        if not self.editable_mode:
            generate_into(package / "_generated")


setup(cmdclass={"build_py": BuildPyWithGenerated})
