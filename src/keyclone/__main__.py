"""``python -m keyclone ...``: the same command line as the ``keyclone`` script (e.g. without the venv's bin on PATH)."""

from .cli.main import main

raise SystemExit(main())
