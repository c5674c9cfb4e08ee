"""Subcommands of the omnideep console command (see omnideep/cli.py)."""
