"""Visualisation helpers for aina-pipe (Rerun recordings)."""
