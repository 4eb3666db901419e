"""Gymnasium environments of the PAM arm (``pamarm.envs``); the environment itself comes with its own issue."""
