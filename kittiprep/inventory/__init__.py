"""``kittiprep inspect``: what a KITTI root holds, before a long job (:mod:`.scan` reads, :mod:`.report` tells)."""
