"""Maps: semantic objects, obstacle / explored / frontier grids, value map."""
