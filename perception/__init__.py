"""screwcell perception."""
