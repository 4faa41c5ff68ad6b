"""The MJCF models, shipped inside the wheel as ``mujoco_rover.models`` (see pyproject.toml)."""
