"""Hydra plugins of minklocpp (found by Hydra's plugin scan of the ``hydra_plugins`` namespace)."""
