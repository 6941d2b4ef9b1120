"""Exports of the cache into other tools' formats (LeRobot datasets)."""
