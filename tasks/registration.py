"""Registers ratsim's gymnasium environments under the ``ratsim/`` namespace.

``import tasks`` calls :func:`register_envs` (gymnasium's own pattern, so
``gymnasium.make("tasks:ratsim/Delivery-v0")`` works in a fresh interpreter); calling it
again is harmless. Entry points are strings, so registering imports no env module. Each
task adds one line to ``ENVIRONMENTS``.
"""

from __future__ import annotations

ENVIRONMENTS: dict[str, str] = {
    "ratsim/RoomLabeling-v0": "tasks.envs.room_labeling_env:RoomLabelingEnv",
    "ratsim/Delivery-v0": "tasks.envs.delivery_env:DeliveryEnv",
    "ratsim/Fetch-v0": "tasks.envs.fetch_env:FetchEnv",
}


def register_envs() -> None:
    """Register every environment in ``ENVIRONMENTS`` that is not registered yet."""
    from gymnasium.envs.registration import register, registry

    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)
