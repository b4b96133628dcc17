"""A system of FMUs (what runs) and the fixed-step master loop (how it is stepped)."""
