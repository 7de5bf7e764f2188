"""The `pr-sim` command line: one module per subcommand."""
