"""`python -m pr_sim` is the `pr-sim` command."""
from pr_sim.cli.exit import entry

entry()
