"""The bodies of the `sicdsl` subcommands, one module per family; `sicdsl/cli.py` dispatches to them.

Each module keeps its heavy imports (MuJoCo, torch) inside the functions that need them, so that building
the command line and answering `sicdsl check` stays fast. Shared helpers live in `common`.
"""
