"""aina-pipe: smart-glasses recordings to dexterous robot-hand policies (AINA).

Importing the package stays cheap and pulls no domain module into any stage's code
fingerprint: the public API (``aina_pipe.open_dataset``) is loaded on first use.
"""


def __getattr__(name: str):
    if name == "open_dataset":
        from aina_pipe.dataset.api import open_dataset

        return open_dataset
    raise AttributeError(f"module 'aina_pipe' has no attribute {name!r}")
