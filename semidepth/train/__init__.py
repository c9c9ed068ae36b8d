"""The SemiDepth trainer: config, schedule, augmentation, checkpoints, the loop, logging, DDP.

``semidepth train`` (:mod:`semidepth.commands.train`) builds a :class:`TrainConfig` from
its arguments and calls :func:`semidepth.train.session.train`, which assembles the parts
and runs :func:`semidepth.train.loop.run`. Submodules are imported on demand (torch is
heavy); import from them directly.
"""
