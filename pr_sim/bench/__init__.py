"""`pr-sim bench`: the loop against bare physics, start-up time and a profile."""
