"""Simulation protocols behind :func:`solver_service.simulate.run_simulation`.

- :mod:`.static`: load stepping of the request's loads to λ = 1 (the original protocol).
- :mod:`.beat`: the heartbeat, a time loop coupled to the R1 closed-loop circulation; a short
  driver over its pieces :mod:`.beat_model`, :mod:`.inflation`, :mod:`.time_step`,
  :mod:`.beat_end` and :mod:`.beat_document`, sharing one :class:`~.beat_state.BeatState`
  (with :mod:`.circulation_seed`, :mod:`.cardiac_phase` and :mod:`.zero_d` beside them).
"""
