"""Small helpers shared by the package's leaves (plotting) and the benchmarks; imports nothing of the package."""
