"""Visual behaviors (thesis 7.6): homing, corridor centering, obstacle avoidance, door passing, missions."""
