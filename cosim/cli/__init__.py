"""The command line the case runners share, and results written atomically."""
