"""`python -m pr_sim` is the `pr-sim` command."""
import sys

from pr_sim.cli.main import main

sys.exit(main())
