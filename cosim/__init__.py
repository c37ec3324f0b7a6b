"""cosim: co-simulation for planning and rehearsing UAV searches at sea."""

__version__ = "0.1.0"
