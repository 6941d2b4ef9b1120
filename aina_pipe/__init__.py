"""aina-pipe: smart-glasses recordings to dexterous robot-hand policies (AINA).

Kept empty on purpose: importing the package must stay cheap and must not pull
domain modules into every stage's code fingerprint.
"""
