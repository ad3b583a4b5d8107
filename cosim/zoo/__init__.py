"""IntersectionZoo benchmark: import its intersections, run and score them as its authors do."""
