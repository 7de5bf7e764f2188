"""The controller blocks of Fig. 4 and Fig. 6, installed as ``pr_sim.controllers``.

Every block imports only :mod:`pr_sim.interface`. Blocks are found by name in
one registry; a user adds their own with :func:`register`::

    import pr_sim
    from pr_sim.controllers import register

    register("stiff-upright", lambda ctx: StiffUpright())    # a C_roll
    pr_sim.run("flat-turn", roll_controller="stiff-upright")
"""
from pr_sim.controllers.registry import build, names, register

__all__ = ["build", "names", "register"]
