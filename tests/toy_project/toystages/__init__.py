"""Toy stages for the engine tests."""
