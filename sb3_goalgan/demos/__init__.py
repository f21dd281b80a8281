from sb3_goalgan.demos.dataset import DemonstrationError, Demonstrations

__all__ = ["DemonstrationError", "Demonstrations"]
