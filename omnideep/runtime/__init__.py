"""The robot's main loop on CPU (thesis ch. 7-8): perception, behaviors, maps, localisation."""
