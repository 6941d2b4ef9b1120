"""Pipeline stages: thin, pure functions binding library code to the stage contract."""
