"""Design analysis of CMD layouts (thesis 3.3) and co-design.

Pure math (no Simulator, no diagram): per-wheel acceleration contributions
(`acceleration`), feasible acceleration sets under torque limits (`sets`),
the power to hold a body velocity (`power`), the motor table (`motors`),
the co-design optimisation (`optimize`); figures (`figures`) and the
``cmd-drake design`` subcommand (`command`) sit on top.
"""
