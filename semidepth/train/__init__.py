"""The SemiDepth trainer: ``semidepth train`` builds a :class:`~semidepth.train.config.TrainConfig` and
calls :func:`semidepth.train.session.train`, which assembles the parts and runs :func:`semidepth.train.loop.run`.
Submodules are imported on demand (torch is heavy); import from them directly.
"""
