"""File input and output: streaming video reading and atomic writes."""
