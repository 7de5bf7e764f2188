"""Files: atomic outputs, the trace, and the Rerun recording."""
