"""Vehicle parameter sets (data files in `vehicles/`) and their strict loader."""
