"""Command-line tools behind ``payload-ctrl`` sub-commands (one module a sub-command)."""
