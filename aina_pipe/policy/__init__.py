"""The point policy: vector-neuron point encoder + transformer predicting future fingertips.

Modules import torch; import them directly (``aina_pipe.policy.model`` etc.) — this package
itself stays empty so that importing ``aina_pipe`` never pulls torch in.
"""
