"""The enhanced quarter car of G. Rill (2006): parameters, characteristics, tire, brake, suspension.

Nothing in this package knows about Gymnasium; it is pure physics over explicit state and
parameter vectors (see :mod:`qcar_gym.model.layout`).
"""
