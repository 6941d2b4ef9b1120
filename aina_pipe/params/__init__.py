"""Every stage's parameters as a typed, frozen dataclass (one module per stage, or per family of
stages): their field defaults are the only defaults. pipeline.yaml names each stage's class
(``params_class``) and holds the values users change and the links between stages; composing
the config fills the rest from the class and checks every value (``aina params STAGE`` lists
them). This package imports nothing heavy: the config composition loads it before any stage.
"""
from aina_pipe.params.base import ParamError, StageParams, describe, field_docs, load_class, param

__all__ = ["ParamError", "StageParams", "describe", "field_docs", "load_class", "param"]
