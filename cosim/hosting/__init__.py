"""FMI hosting: one FMU instance driven through fmpy, and what its model description declares."""
