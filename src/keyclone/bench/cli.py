"""Registers the ``keyclone bench ...`` subcommands: one module of this package each.

Each module in ``BENCH_MODULES`` has ``register(bench_subparsers)``, which adds its
subcommand and sets ``func(args) -> int``; heavy imports happen inside the handlers.
"""

from __future__ import annotations

import importlib

BENCH_MODULES = (
    "keyclone.bench.keyposes",  # bench keyposes
    "keyclone.bench.ik",  # bench ik
    "keyclone.bench.library",  # bench library
    "keyclone.bench.dedupe",  # bench dedupe
    "keyclone.bench.codebook",  # bench codebook
    "keyclone.bench.link",  # bench link
    "keyclone.bench.replay",  # bench replay
    "keyclone.bench.camera",  # bench camera
    "keyclone.bench.memory",  # bench memory
)


def register(bench_subparsers) -> None:
    for name in BENCH_MODULES:
        importlib.import_module(name).register(bench_subparsers)
