"""``make_backend(name, **options)``: a backend by name, importing only its module."""

from __future__ import annotations

import importlib

from ..errors import InputError
from .backend import MotorBackend

# name -> (module, class, what to install / check when the import fails)
BACKENDS: dict[str, tuple[str, str, str]] = {
    "mock": ("keyclone.robot.mock", "MockBackend", "nothing (pure numpy)"),
    "sim": ("keyclone.robot.sim", "SimBackend", "mujoco (`pip install mujoco`)"),
    "dynamixel": ("keyclone.robot.dynamixel", "DynamixelBackend", "dynamixel-sdk and pyserial"),
}


def make_backend(name: str, **options) -> MotorBackend:
    """A new, not yet connected backend. ``options`` go to its constructor."""
    if name not in BACKENDS:
        raise InputError(f"unknown backend {name!r}; expected one of: {', '.join(BACKENDS)}")
    mod_name, cls_name, needs = BACKENDS[name]
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        raise InputError(f"backend {name!r} is not available ({e}); it needs {needs}") from e
    try:
        return getattr(mod, cls_name)(**options)
    except TypeError as e:
        raise InputError(f"backend {name!r}: bad options {sorted(options)} ({e})") from e
