"""``python -m adaptive_control.config``: print the parameter reference (docs/parameters.md)."""
from adaptive_control.config.nodes import reference

print(reference(), end='')
