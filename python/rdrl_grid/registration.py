"""Registration with gymnasium: ``gymnasium.make("rdrl_grid/VoltVar-v0", case=...)`` and
``gymnasium.make_vec("rdrl_grid/VoltVar-v0", num_envs=8,
vectorization_mode="vector_entry_point")`` (the Rust-threaded vector environment)."""

import gymnasium as gym

ENVS = {
    "rdrl_grid/VoltVar-v0": (
        "rdrl_grid.volt_var:VoltVarEnv",
        "rdrl_grid.volt_var:VoltVarVectorEnv",
    ),
    "rdrl_grid/BatteryDispatch-v0": (
        "rdrl_grid.battery:BatteryDispatchEnv",
        "rdrl_grid.battery:BatteryDispatchVectorEnv",
    ),
}


def register_envs() -> None:
    """Registers every environment of the package (done on import; idempotent)."""
    for env_id, (entry, vector_entry) in ENVS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry,
            vector_entry_point=vector_entry,
            # The environments truncate their own episodes and check their own inputs.
            disable_env_checker=True,
        )
