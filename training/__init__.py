"""Training side of mdot-live: dataset loading, IK, re-timing, preparation, segments, losses, training."""
