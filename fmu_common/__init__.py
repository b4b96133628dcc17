"""What every FMU of this project shares: a crash-proof pythonfmu base class with units."""
from .slave import SafeSlave

__all__ = ["SafeSlave"]
