"""Integrators: Rill's modified implicit Euler (split and joint form), textbook explicit and
implicit Euler, and the BDF reference (:func:`qcar_gym.simulation.reference_states`)."""
