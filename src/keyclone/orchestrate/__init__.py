"""keyclone.orchestrate: ``keyclone demo``, the paper's experiment end to end (keygen, robot and stream as processes)."""
