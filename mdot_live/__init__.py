"""mdot-live: listen to music, make a robot dance to it, live (MDOT-Net)."""

__version__ = "0.1.0"
