"""`python -m auvctl` is the `auvctl` command."""

from auvctl.cli import main

main()
