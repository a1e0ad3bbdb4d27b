"""`python -m auvctl` is the `auvctl` command."""

from auvctl.app.cli import main

main()
