"""Bundled campaign specs (TOML), loaded by :func:`mujoco_rover.campaign.spec.resolve`."""
