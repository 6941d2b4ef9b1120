"""Recording readers: real Project Aria VRS/MPS (:mod:`.aria`) and simulated recordings.

Nothing heavy is imported here: ``import aina_pipe.sources`` must stay cheap, and
each reader module imports its third-party library (projectaria_tools, ...) inside
the functions that need it.
"""
