"""screwcell quality."""
