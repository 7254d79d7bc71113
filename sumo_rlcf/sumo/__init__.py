"""The SUMO plugin: trained policies drive selected vehicles of an ordinary ``.sumocfg``.

Modules, from SUMO outwards:

``adapter``    the one module that imports libsumo / traci; SUMO's API in SI units
``scenario``   reading and checking a ``.sumocfg`` and its files before SUMO starts
``profiles``   ``rlcf.speed_profile`` values: CSV files and OU leaders
``control``    which vehicles the policies drive; the per-step command; IDM stand-ins
``runner``     one simulation: options, the control loop, metrics and plot series
``metrics``    streaming per-vehicle statistics and loop flows
``plots``      PNG figures of a run and of an RL-vs-IDM comparison
``batch``      checks, one process per simulation, all-or-nothing outputs
``networks``   the road networks (``python -m sumo_rlcf.sumo.networks``)
``benchmark``  1000 vehicles, RL against IDM (``python -m sumo_rlcf.sumo.benchmark``)

The command is ``python -m sumo_rlcf.run`` (see ``scenarios/README.md``).
"""
