"""Training data: episodes and windows cut from the cached `augment` entry, the paper's
augmentation, a torch Dataset, and :func:`aina_pipe.dataset.api.open_dataset`."""
