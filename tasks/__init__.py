"""Gymnasium environments over task objects, scoring and the baseline agents.

Importing the package registers the ``ratsim/*`` environments with gymnasium (its own
pattern: ``gymnasium.make("tasks:ratsim/Delivery-v0")`` imports this package first); that
registration is the import's only side effect. See :mod:`tasks.registration`.
"""

from tasks.registration import register_envs

register_envs()
