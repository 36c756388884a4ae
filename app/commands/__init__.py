"""Subcommands of the command line, one module each (see app/cli.py for the contract)."""
