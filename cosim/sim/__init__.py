"""Co-simulation: the SUMO plant (the one module that talks to libsumo), the step loop, and what a
connected vehicle receives (SPaT, V2X messages, the lossy channel, equipment)."""
