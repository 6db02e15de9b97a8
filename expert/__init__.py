"""expert: energy-optimal trajectories of the underactuated RR arm by the paper's variational method."""
