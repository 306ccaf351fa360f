"""Controllers: the paper's, the energy-based baseline, the robust variants; the planned trajectory."""
