"""Missions, sub-missions and trajectories as data (thesis ch. 3, appendix A)."""
