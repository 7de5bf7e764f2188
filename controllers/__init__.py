"""The controller blocks of Fig. 4 and Fig. 6, installed as ``pr_sim.controllers``.

Every block imports only :mod:`pr_sim.interface`.
"""
