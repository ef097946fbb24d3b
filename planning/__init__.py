"""screwcell planning."""
