"""Recorded demonstrations on disk (Arrow), and recording them with the scripted experts.

Imports envs and experts; nothing above."""
