"""Experiments of the paper's section 6, regenerated here (``emcon-simhost reproduce``)."""
