"""taichi_tube: batch SPH fluid simulation with Tube Maps boundary handling."""
__version__ = "0.1.0"
