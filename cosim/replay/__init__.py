"""Replay of finished runs: a self-contained SUMO export, sumo-gui views, snapshots and movies."""
