"""Bundled scenarios (TOML), loaded by :func:`mujoco_rover.scenario.bundled`."""
