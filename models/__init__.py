"""MJCF models of the PAM arm, installed as package data (``pamarm.models``)."""

from pathlib import Path

#: Folder of the 2-DOF chain-driven PAM arm: ``arm.xml``, ``scene.xml``, ``README.md``.
PAM_ARM = Path(__file__).resolve().parent / "pam_arm"
