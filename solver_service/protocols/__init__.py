"""Simulation protocols behind :func:`solver_service.simulate.run_simulation`.

- :mod:`.static`: load stepping of the request's loads to λ = 1 (the original protocol).
- :mod:`.beat`: the heartbeat, a time loop coupled to the R1 closed-loop circulation.
"""
