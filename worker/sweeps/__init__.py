"""Scripts of parameter sweeps and method diagnostics (each says which data it looked at)."""
