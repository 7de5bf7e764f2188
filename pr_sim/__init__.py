"""pr-sim: MuJoCo simulation of a personal robot with lateral-acceleration roll control."""
__version__ = "0.1.0"
