"""The project's FMUs: the registry of names and files, and building them with pythonfmu."""
