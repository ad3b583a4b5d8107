"""Settings: the scenario file's schema and loader, and each section's frozen dataclasses."""
