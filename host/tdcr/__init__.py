"""tdcr: host tool and Python API for tendon-driven continuum robots.

    import tdcr
    with tdcr.connect() as robot:      # the running sim, or tdcr.connect("lab.toml")
        robot.home()
        robot.move(position=(0.03, 0.0, 0.217))

tdcr.kinematics and tdcr.motion work without a connection. See docs/api.md.
"""

__version__ = "0.1.0"

_LAZY = {"connect": ("tdcr.session", "connect"), "Session": ("tdcr.session", "Session"),
         "load_robot": ("tdcr.robot", "load_robot")}
_SUBMODULES = {"kinematics", "motion", "session", "robot", "sim", "errors"}


def __getattr__(name):
    # Loaded on first use: `tdcr --version` and `import tdcr` stay fast, and need no dialect.
    import importlib
    if name in _LAZY:
        module, attribute = _LAZY[name]
        return getattr(importlib.import_module(module), attribute)
    if name in _SUBMODULES:
        return importlib.import_module(f"tdcr.{name}")
    raise AttributeError(f"module 'tdcr' has no attribute {name!r}")


__all__ = ["__version__", "connect", "Session", "load_robot", "kinematics", "motion"]
