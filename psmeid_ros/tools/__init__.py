"""Command-line tools behind ``psmeid <command>`` (thin: parse, call the core, write)."""
