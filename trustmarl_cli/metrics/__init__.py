"""Per-step records -> per-vehicle, per-episode and per-interval tables."""
